"""Loads trials.csv and participants.csv as an analyst would (pandas.read_csv, no
arguments) and checks every column's dtype: numbers are numbers, text is text, empty
fields are missing values. Run by tests/export.rs: python3 pandas_dtypes.py TRIALS PARTICIPANTS."""
import sys

import pandas as pd
from pandas.api.types import is_float_dtype, is_integer_dtype, is_object_dtype

trials = pd.read_csv(sys.argv[1])
participants = pd.read_csv(sys.argv[2])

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


check(trials, "trials", INTEGER, FLOAT, TEXT)
check(participants, "participants",
      {"participant", "row", "consented", "device_changes", "kept_despite_rules"},
      {"age", "screen_width", "screen_height", "viewport_width", "viewport_height", "device_pixel_ratio",
       "smallest_screen_width", "smallest_screen_height"},
      {"study", "external_id", "method", "state", "exclusion_reason", "gender", "created_at", "finished_at",
       "pointer", "user_agent", "withdrawn_at", "consent_version", "language"})

# Values read back as written.
shape = trials[trials.part == "shape"].iloc[0]
if shape.angle_error_deg != 12.5 or not pd.isna(shape.tilt_error_deg):
    problems.append(f"shape row read back as {shape.to_dict()}")
if trials[trials.part == "depth"].iloc[0].depth_error != 1:
    problems.append("depth_error did not read back as 1")
if pd.to_datetime(participants.finished_at, utc=True).notna().sum() != 1:
    problems.append("finished_at is not one timestamp and one missing value")
if pd.to_datetime(trials.received_at, utc=True).isna().any():
    problems.append("received_at is not a timestamp pandas parses")

if problems:
    print("\n".join(problems))
    sys.exit(1)
print(f"pandas {pd.__version__}: {len(trials)} trials, {len(participants)} participants, dtypes as expected")
