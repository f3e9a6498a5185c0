-- A study may require Prolific's ids (sqlite): when prolific_study_id is set, a link must
-- carry PROLIFIC_PID, SESSION_ID and this STUDY_ID, and a panel id resumes its
-- participant only with the SESSION_ID it joined with.
ALTER TABLE studies ADD COLUMN prolific_study_id TEXT;
