-- Pilot runs and the text task's own scenes (sqlite).
-- 1 for a pilot run: an experimenter trying the study as a participant, from the
-- dashboard. Pilots hold no Latin-square cell, count against no cap, and are left out
-- of every statistic and of the default exports; deleting one deletes its rows.
ALTER TABLE participants ADD COLUMN pilot INTEGER NOT NULL DEFAULT 0 CHECK (pilot IN (0, 1));
-- A scene's task may now be 'text': a label placed on its own for the text task
-- (`text_task: "fresh"`), so that the word retyped was never seen in another trial.
-- SQLite cannot change a CHECK in place; nothing refers to scenes, so the table is
-- rebuilt as it was with the wider CHECK.
CREATE TABLE scenes_new (
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    scene_id TEXT NOT NULL,
    position INTEGER NOT NULL,
    task TEXT NOT NULL CHECK (task IN ('shape', 'depth', 'text')),
    practice INTEGER NOT NULL CHECK (practice IN (0, 1)),
    model TEXT NOT NULL,
    spec TEXT NOT NULL,
    truth TEXT NOT NULL,
    PRIMARY KEY (study_id, scene_id)
);
INSERT INTO scenes_new (study_id, scene_id, position, task, practice, model, spec, truth)
    SELECT study_id, scene_id, position, task, practice, model, spec, truth FROM scenes;
DROP TABLE scenes;
ALTER TABLE scenes_new RENAME TO scenes;
-- The default consent text said "about 20 minutes" and "and nothing else", neither of
-- which was true. The consent screen now states the estimated duration and the list of
-- what is recorded itself; studies that kept the default get the corrected one, except
-- closed ones, whose text is the record of what their participants agreed to.
UPDATE studies SET consent_text = 'This study is about how people see the shape and depth of semi-transparent objects on a screen. You will set the orientation of small gauges, decide which of two labels is closer to a surface, and retype short words. Taking part is voluntary, and you may stop at any time by closing the page. The data are stored without your name and used for research only.'
    WHERE status <> 'closed' AND consent_text = 'This study is about how people see the shape and depth of semi-transparent objects on a screen. It takes about 20 minutes. You will set the orientation of small gauges, decide which of two labels is closer to a surface, and retype short words. We record your answers, how long each took, your age and your gender, and nothing else; the data are stored without your name and used for research only. You may stop at any time by closing the page.';
