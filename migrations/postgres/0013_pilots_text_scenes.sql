-- Pilot runs and the text task's own scenes (postgres).
-- 1 for a pilot run: an experimenter trying the study as a participant, from the
-- dashboard. Pilots hold no Latin-square cell, count against no cap, and are left out
-- of every statistic and of the default exports; deleting one deletes its rows.
ALTER TABLE participants ADD COLUMN pilot BIGINT NOT NULL DEFAULT 0 CHECK (pilot IN (0, 1));
-- A scene's task may now be 'text': a label placed on its own for the text task
-- (`text_task: "fresh"`), so that the word retyped was never seen in another trial.
ALTER TABLE scenes DROP CONSTRAINT scenes_task_check;
ALTER TABLE scenes ADD CONSTRAINT scenes_task_check CHECK (task IN ('shape', 'depth', 'text'));
-- The default consent text said "about 20 minutes" and "and nothing else", neither of
-- which was true. The consent screen now states the estimated duration and the list of
-- what is recorded itself; studies that kept the default get the corrected one, except
-- closed ones, whose text is the record of what their participants agreed to.
UPDATE studies SET consent_text = 'This study is about how people see the shape and depth of semi-transparent objects on a screen. You will set the orientation of small gauges, decide which of two labels is closer to a surface, and retype short words. Taking part is voluntary, and you may stop at any time by closing the page. The data are stored without your name and used for research only.'
    WHERE status <> 'closed' AND consent_text = 'This study is about how people see the shape and depth of semi-transparent objects on a screen. It takes about 20 minutes. You will set the orientation of small gauges, decide which of two labels is closer to a surface, and retype short words. We record your answers, how long each took, your age and your gender, and nothing else; the data are stored without your name and used for research only. You may stop at any time by closing the page.';
