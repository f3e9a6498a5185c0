"""Loads trials.csv and participants.csv as an analyst would (pandas.read_csv, no
arguments) and checks every column's dtype: numbers are numbers, text is text, empty
fields are missing values. Run by tests/export.rs: python3 pandas_dtypes.py TRIALS
PARTICIPANTS [--shared]; with --shared, the de-identified files (`--deidentify`): no panel
id, clock times as seconds since consent (numbers)."""
import sys

import pandas as pd
from pandas.api.types import is_float_dtype, is_integer_dtype, is_object_dtype

trials = pd.read_csv(sys.argv[1])
participants = pd.read_csv(sys.argv[2])
shared = "--shared" in sys.argv[3:]
# Seconds since consent in a shared file: whole numbers, missing where there is no time.
SINCE_CONSENT = {"received_at", "created_at", "finished_at", "withdrawn_at"}

# timing_invalid: judged for every trial the server stores (the time itself is checked).
INTEGER = {"participant", "practice", "excluded", "withdrawn", "position", "attention_check", "timing_invalid"}
FLOAT = {
    "time_ms", "angle_error_deg", "tilt_error_deg", "slant_error_deg",
    "abs_tilt_error_deg", "abs_slant_error_deg",
    # 0/1 with missing values where the part does not record them: float with NaN.
    "depth_error", "text_error", "text_unreadable",
    # Shape trials only: NaN elsewhere.
    "gauge_initial_slant_deg", "gauge_initial_tilt_deg",
    # Attention checks only; and what the page measured (missing where it sent nothing).
    "attention_failed", "stimulus_css_px", "stimulus_device_px",
    "hidden_ms", "focus_losses", "fullscreen_exits",
}
TEXT = {"study", "external_id", "method", "model", "part", "trial", "scene", "stimulus",
        "response", "renderer_version", "received_at", "idempotency_key",
        # hidden, outage, resize (comma-separated); empty where the time counts.
        "timing_invalid_reason"}

problems = []


def check(frame, name, integer, floats, text):
    for c in frame.columns:
        d = frame[c].dtype
        if c in integer and not is_integer_dtype(d):
            problems.append(f"{name}.{c}: {d}, expected an integer")
        elif c in floats and not is_float_dtype(d):
            problems.append(f"{name}.{c}: {d}, expected a float")
        elif c in text and not is_object_dtype(d):
            # A column empty in every row has nothing to type: pandas reads NaN floats.
            if frame[c].isna().all():
                print(f"note: {name}.{c} is empty in every row (read as {d})")
            else:
                problems.append(f"{name}.{c}: {d}, expected text")
        elif c not in integer | floats | text:
            problems.append(f"{name}.{c}: a column this check does not know")


PARTICIPANT_INTEGER = {"participant", "row", "consented", "device_changes", "kept_despite_rules"}
PARTICIPANT_FLOAT = {"age", "screen_width", "screen_height", "viewport_width", "viewport_height",
                     "device_pixel_ratio", "smallest_screen_width", "smallest_screen_height"}
PARTICIPANT_TEXT = {"study", "external_id", "method", "state", "exclusion_reason", "gender", "created_at",
                    "finished_at", "pointer", "user_agent", "withdrawn_at", "consent_version", "language"}
if shared:
    for name, frame in (("trials", trials), ("participants", participants)):
        if "external_id" in frame.columns:
            problems.append(f"{name}: a shared file with external_id")
    # Every value a number; empty in every row (nobody withdrew) reads as float NaN too.
    TEXT -= SINCE_CONSENT
    PARTICIPANT_TEXT -= SINCE_CONSENT
    INTEGER |= {"received_at"}
    PARTICIPANT_INTEGER |= {"created_at"}
    PARTICIPANT_FLOAT |= {"finished_at", "withdrawn_at"}
check(trials, "trials", INTEGER, FLOAT, TEXT)
check(participants, "participants", PARTICIPANT_INTEGER, PARTICIPANT_FLOAT, PARTICIPANT_TEXT)

# Values read back as written.
shape = trials[trials.part == "shape"].iloc[0]
if shape.angle_error_deg != 12.5 or not pd.isna(shape.tilt_error_deg):
    problems.append(f"shape row read back as {shape.to_dict()}")
if trials[trials.part == "depth"].iloc[0].depth_error != 1:
    problems.append("depth_error did not read back as 1")
if shared:
    if participants.finished_at.notna().sum() != 1 or (participants.finished_at.dropna() < 0).any():
        problems.append("finished_at is not one number of seconds and one missing value")
    if (participants.created_at != 0).any() or trials.received_at.isna().any():
        problems.append("created_at is not 0 s after consent, or a trial has no received_at")
else:
    if pd.to_datetime(participants.finished_at, utc=True).notna().sum() != 1:
        problems.append("finished_at is not one timestamp and one missing value")
    if pd.to_datetime(trials.received_at, utc=True).isna().any():
        problems.append("received_at is not a timestamp pandas parses")

if problems:
    print("\n".join(problems))
    sys.exit(1)
print(f"pandas {pd.__version__}: {len(trials)} trials, {len(participants)} participants, dtypes as expected"
      + (" (shared)" if shared else ""))
