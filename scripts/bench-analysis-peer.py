#!/usr/bin/env python3
"""The peer of `diaphane analyze`: the same statistics from pandas, scipy and statsmodels,
timed against the binary on the same trials.csv. Driven by scripts/bench-analysis-peer.sh.

  generate --trials N --seed S --out FILE [--order export|sorted]
                                            a seeded trials.csv of the thesis's design, its
                                            rows in export order (interleaved; the default)
                                            or sorted by participant
  peer FILE [--results OUT] [--mixed-budget S]
                                            the analysis, timed stage by stage (JSON on stdout)
  bench --bin BIN --csv FILE --repeat R     peer and diaphane alternately, then the table
                                            and the check that both computed the same numbers

The peer is written as an analyst fluent in pandas would write it (one groupby per part,
library calls for every test), not a transcription of Diaphane's loops: the point is to
compare against what people would otherwise run. Its numbers are checked against
Diaphane's JSON, so the timings compare like with like.
"""

import time

# Started before the heavy imports so that their cost can be reported, apart from the
# stages (an analyst pays it once per session, not once per analysis).
T_START = time.perf_counter()

import argparse
import json
import os
import platform
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import scipy
import statsmodels
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.oneway import anova_oneway
from statsmodels.stats.proportion import confint_proportions_2indep, proportion_confint, proportions_ztest

T_IMPORTED = time.perf_counter()

CONFIDENCE = 0.95
ALPHA = 1 - CONFIDENCE
METHODS = ["classic", "ghosting", "labels-over", "opaque"]
MODELS = ["adk", "adr1", "gramicidin", "hiv-protease"]
PARTS = ["shape", "depth", "text"]
# Signed tilt error is not summarised (Diaphane reports |tilt error| only, as the thesis
# did: a mean of signed angles hides 180° reversals), so the peer leaves it out too.
# Diaphane also cuts intervals to each variable's range (analysis::domain); at this
# benchmark's sizes no interval comes near a bound, so the peer needs no cut.
SHAPE_VARIABLES = ["angle_error_deg", "abs_tilt_error_deg", "abs_slant_error_deg", "slant_error_deg"]
RATE_OF_PART = {"depth": "depth_error", "text": "text_error"}
# Each part's variables in the order Diaphane reports them (study/src/part.rs).
PART_VARIABLES = {
    "shape": SHAPE_VARIABLES + ["time_ms"],
    "depth": ["depth_error", "time_ms"],
    "text": ["text_error", "time_ms"],
}
# trials.csv's columns that `analyze` reads, in `export trials`'s order
# (server/src/export.rs TRIAL_COLUMNS, less the ones no statistic uses: study,
# external_id, trial, scene, stimulus, response, renderer_version, received_at,
# idempotency_key).
COLUMNS = [
    "participant",
    "method",
    "model",
    "part",
    "practice",
    "excluded",
    "time_ms",
    "angle_error_deg",
    "tilt_error_deg",
    "slant_error_deg",
    "abs_tilt_error_deg",
    "abs_slant_error_deg",
    "depth_error",
    "text_error",
]
TRIALS_PER_PARTICIPANT = 200
PRACTICE_SHARE = 0.02


def scale(variable):
    if variable == "time_ms":
        return "log"
    return "rate" if variable in RATE_OF_PART.values() else "mean"


# --------------------------------------------------------------------------- generate


def generate(trials, seed, out, order="sorted"):
    """A study in the thesis's design, vectorised: participants in contiguous blocks of
    ~200 trials, one method each (round robin), every model in every part, session order
    shape → depth → text (4 : 4 : 1 trials), participant random effects on every
    variable as in scripts/reference/analysis-vectors.py."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    n_participants = max(8, trials // TRIALS_PER_PARTICIPANT)
    i = np.arange(trials)
    pid = i * n_participants // trials
    count = np.bincount(pid, minlength=n_participants)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    frac = (i - first[pid]) / count[pid]  # position in the session, [0, 1)
    part = np.where(frac < 4 / 9, 0, np.where(frac < 8 / 9, 1, 2))
    part_start = np.array([0, 4 / 9, 8 / 9])[part]
    part_len = np.array([4 / 9, 4 / 9, 1 / 9])[part]
    slot = np.minimum(((frac - part_start) / part_len * 4).astype(np.int64), 3)
    # Rows of the Latin square rotate the model order; methods go round robin.
    model = (slot + pid // 4) % 4
    method = pid % 4

    u = rng.normal(0.0, 6.0, n_participants)[pid]
    u_time = rng.normal(0.0, 0.25, n_participants)[pid]
    u_rate = rng.normal(0.0, 0.8, n_participants)[pid]
    is_shape, is_depth, is_text = part == 0, part == 1, part == 2
    median_ms = np.array([3500.0, 2000.0, 1500.0])[part]
    time_ms = np.exp(np.log(median_ms) + 0.1 * method + u_time + rng.normal(0.0, 0.45, trials))
    base = 25.0 + 4.0 * method + (2.0 * model - 3.0) + u
    angle = np.abs(base + rng.normal(0.0, 9.0, trials))
    # Signed errors and their absolute values, as scoring computes both from one answer.
    tilt = rng.normal(u / 3.0, 12.0 + 2.0 * method)
    slant = rng.normal(2.0 + u / 2.0 + method, 10.0)
    depth_p = 1 / (1 + np.exp(-(-0.6 + 0.3 * method + 0.1 * (model - 1.5) + u_rate)))
    text_p = 1 / (1 + np.exp(-(-2.2 + 0.3 * method + 0.5 * u_rate)))
    draw = rng.random(trials)
    nan = np.nan
    df = pd.DataFrame(
        {
            "participant": pid + 1,
            "method": np.array(METHODS)[method],
            "model": np.array(MODELS)[model],
            "part": np.array(PARTS)[part],
            "practice": (rng.random(trials) < PRACTICE_SHARE).astype(np.int8),
            "excluded": np.zeros(trials, dtype=np.int8),
            "time_ms": time_ms,
            "angle_error_deg": np.where(is_shape, angle, nan),
            "tilt_error_deg": np.where(is_shape, tilt, nan),
            "slant_error_deg": np.where(is_shape, slant, nan),
            "abs_tilt_error_deg": np.where(is_shape, np.abs(tilt), nan),
            "abs_slant_error_deg": np.where(is_shape, np.abs(slant), nan),
            # Nullable integers: 0/1 where the part has the variable, an empty cell elsewhere.
            "depth_error": pd.Series(draw < depth_p, dtype="Int8").where(is_depth),
            "text_error": pd.Series(draw < text_p, dtype="Int8").where(is_text),
        },
        columns=COLUMNS,
    )
    if order == "export":
        # An export lists trials as they arrived (`ORDER BY t.id`): participants who take
        # the study at the same time interleave, each one's trials in their session's
        # order. Each session starts at a seeded random time over a span 50 sessions
        # long, so that ~100 run at once (5,000 participants) and neighbouring rows
        # seldom share a participant; its trials follow at its own times. The sorted file
        # is this one stably sorted by participant: the friendly order of earlier figures.
        arrival = np.random.default_rng(seed + 1)
        session_ms = count * 2500.0
        start = arrival.uniform(0.0, 50.0 * session_ms.mean(), n_participants)[pid]
        within = pd.Series(time_ms).groupby(pid).cumsum().to_numpy()
        df = df.iloc[np.argsort(start + within, kind="stable")]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(".partial")
    # CRLF like `export trials`; six significant digits (what a stored time or angle holds).
    df.to_csv(partial, index=False, float_format="%.6g", lineterminator="\r\n")
    partial.rename(out)
    print(
        json.dumps(
            {
                "file": str(out),
                "trials": trials,
                "order": order,
                "participants": int(n_participants),
                "practice_rows": int(df.practice.sum()),
                "bytes": out.stat().st_size,
                "seconds": round(time.perf_counter() - t0, 3),
            }
        )
    )


# --------------------------------------------------------------------------- the peer


def read_trials(path):
    df = pd.read_csv(
        path,
        usecols=COLUMNS,
        dtype={"method": "category", "model": "category", "part": "category", "practice": "int8", "excluded": "int8"},
    )
    return df[(df.practice == 0) & (df.excluded == 0)]


def t_summary(count, mean, sd):
    """t interval of the mean from per-group count, mean and SD (vectorised)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        half = stats.t.ppf(1 - ALPHA / 2, count - 1) * sd / np.sqrt(count)
    return mean - half, mean + half


def hedges_g(xa, xb):
    na, nb = len(xa), len(xb)
    pooled = np.sqrt(((na - 1) * np.var(xa, ddof=1) + (nb - 1) * np.var(xb, ddof=1)) / (na + nb - 2))
    return (1 - 3 / (4 * (na + nb) - 9)) * (np.mean(xa) - np.mean(xb)) / pooled


def welch_rows(part, variable, groups, log):
    """Welch's t of every pair of methods (on logs for times: a ratio), Holm over them."""
    rows = []
    for a, b in combinations(sorted(groups), 2):
        xa, xb = groups[a], groups[b]
        r = stats.ttest_ind(xa, xb, equal_var=False)
        lo, hi = r.confidence_interval(CONFIDENCE)
        est = np.mean(xa) - np.mean(xb)
        if log:
            est, lo, hi = np.exp(est), np.exp(lo), np.exp(hi)
        rows.append(
            {
                "part": part,
                "variable": variable,
                "a": a,
                "b": b,
                "n_a": len(xa),
                "n_b": len(xb),
                "estimate": est,
                "ci_low": lo,
                "ci_high": hi,
                "p": r.pvalue,
                "test": "welch-log" if log else "welch",
                "hedges_g": None if log else hedges_g(xa, xb),
            }
        )
    return rows


def newcombe_rows(part, variable, counts):
    """Differences of error rates: Newcombe's hybrid score interval, the pooled z test."""
    rows = []
    for a, b in combinations(sorted(counts), 2):
        (xa, na), (xb, nb) = counts[a], counts[b]
        lo, hi = confint_proportions_2indep(xa, na, xb, nb, method="newcomb", compare="diff", alpha=ALPHA)
        _, p = proportions_ztest([xa, xb], [na, nb])
        rows.append(
            {
                "part": part,
                "variable": variable,
                "a": a,
                "b": b,
                "n_a": int(na),
                "n_b": int(nb),
                "estimate": xa / na - xb / nb,
                "ci_low": max(lo, -1.0),
                "ci_high": min(hi, 1.0),
                "p": p,
                "test": "newcombe",
                "hedges_g": None,
            }
        )
    return rows


def holm_adjust(p):
    """Holm's step-down p values. The same numbers as statsmodels' multipletests(method=
    "holm") (checked on every results run), without its gc.collect() on each call:
    ~50 ms a call on this heap, a cost of the library's memory hygiene, not of Holm."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(np.maximum.accumulate(p[order] * np.arange(len(p), 0, -1)), 1.0)
    out = np.empty_like(adjusted)
    out[order] = adjusted
    return out


def holm(rows):
    if rows:
        for r, p in zip(rows, holm_adjust([r["p"] for r in rows])):
            r["p_holm"] = p
    return rows


def welch_anova_row(part, variable, groups, log):
    w = anova_oneway([groups[m] for m in sorted(groups)], use_var="unequal", welch_correction=True)
    return {
        "part": part,
        "variable": variable,
        "test": "welch-anova-log" if log else "welch-anova",
        "statistic": w.statistic,
        "df1": w.df_num,
        "df2": w.df_denom,
        "p": w.pvalue,
    }


def summary_rows(part, variable, n, participants, trials, est, sd, lo, hi):
    """One summary row a method (the index of `n`), as Diaphane's report writes them."""
    return [
        {
            "part": part,
            "variable": variable,
            "method": method,
            "n": int(n[method]),
            "participants": int(participants[method]),
            "trials": int(trials[method]),
            "estimate": est[method],
            "sd": sd[method],
            "ci_low": lo[method],
            "ci_high": hi[method],
        }
        for method in n.index
    ]


def participant_level(df):
    """One value per participant (mean; mean log time; error proportion), then t
    intervals, Welch, Welch's ANOVA over those values."""
    summaries, comparisons, omnibus = [], [], []
    for part, d in df.groupby("part", observed=True, sort=False):
        variables = PART_VARIABLES[part]
        d = d[["method", "participant"] + variables].assign(time_ms=np.log(d.time_ms))
        by_participant = d.groupby(["method", "participant"], observed=True)[variables]
        values = by_participant.mean()
        trials = d.groupby("method", observed=True)[variables].count()
        agg = values.groupby(level="method", observed=True).agg(["count", "mean", "std"])
        for variable in variables:
            kind = scale(variable)
            a = agg[variable]
            lo, hi = t_summary(a["count"], a["mean"], a["std"])
            est = a["mean"]
            if kind == "log":
                est, lo, hi = np.exp(est), np.exp(lo), np.exp(hi)
            elif kind == "rate":
                lo, hi = lo.clip(lower=0.0), hi.clip(upper=1.0)
            participants = a["count"]
            summaries += summary_rows(part, variable, a["count"], participants, trials[variable], est, a["std"], lo, hi)
            column = values[variable].dropna()
            groups = {m: g.to_numpy() for m, g in column.groupby(level="method", observed=True)}
            comparisons += holm(welch_rows(part, variable, groups, kind == "log"))
            omnibus.append(welch_anova_row(part, variable, groups, kind == "log"))
    return {"summaries": summaries, "comparisons": comparisons, "omnibus": omnibus}


def trial_level(df):
    """Every trial as an observation (the thesis's analysis): t and log-t intervals,
    adjusted-Wald rates, Welch / Newcombe, Welch's ANOVA / χ²."""
    summaries, comparisons, omnibus = [], [], []
    for part, d in df.groupby("part", observed=True, sort=False):
        variables = PART_VARIABLES[part]
        d = d[["method", "participant"] + variables].assign(time_ms=np.log(d.time_ms))
        by_method = d.groupby("method", observed=True)
        agg = by_method[variables].agg(["count", "mean", "std", "sum"])
        for variable in variables:
            kind = scale(variable)
            a = agg[variable]
            present = d[d[variable].notna()]
            participants = present.groupby("method", observed=True).participant.nunique()
            if kind == "rate":
                x, n = a["sum"], a["count"]
                lo, hi = (pd.Series(np.asarray(v), index=a.index) for v in proportion_confint(x, n, alpha=ALPHA, method="agresti_coull"))
                # Exact at the edges, as Diaphane reports them: 0 errors → 0, all → 1.
                lo, hi = lo.where(x > 0, 0.0), hi.where(x < n, 1.0)
                est, sd = x / n, pd.Series(np.nan, index=a.index)
            else:
                lo, hi = t_summary(a["count"], a["mean"], a["std"])
                est, sd = a["mean"], a["std"]
                if kind == "log":
                    est, lo, hi = np.exp(est), np.exp(lo), np.exp(hi)
            summaries += summary_rows(part, variable, a["count"], participants, a["count"], est, sd, lo, hi)
            if kind == "rate":
                counts = {m: (int(a["sum"][m]), int(a["count"][m])) for m in a.index}
                comparisons += holm(newcombe_rows(part, variable, counts))
                table = np.array([[x, n - x] for x, n in (counts[m] for m in sorted(counts))])
                chi2, p, dof, _ = stats.chi2_contingency(table, correction=False)
                omnibus.append(
                    {"part": part, "variable": variable, "test": "chi-square", "statistic": chi2, "df1": dof, "df2": None, "p": p}
                )
            else:
                groups = {m: g.to_numpy() for m, g in present.groupby("method", observed=True)[variable]}
                comparisons += holm(welch_rows(part, variable, groups, kind == "log"))
                omnibus.append(welch_anova_row(part, variable, groups, kind == "log"))
    return {"summaries": summaries, "comparisons": comparisons, "omnibus": omnibus}


class OverBudget(Exception):
    pass


def mixed_one_variable(df, budget_s):
    """statsmodels MixedLM, value ~ method + model + (1 | participant) by REML, on shape
    angle_error_deg only (Diaphane fits all eight continuous variables). Stopped after
    `budget_s`: statsmodels walks the participants in Python at every evaluation."""
    import statsmodels.formula.api as smf

    def stop(signum, frame):
        raise OverBudget()

    d = df[(df.part == "shape") & df.angle_error_deg.notna()]
    d = d.assign(method=d.method.astype(str), model=d.model.astype(str))
    signal.signal(signal.SIGALRM, stop)
    signal.setitimer(signal.ITIMER_REAL, budget_s)
    t0 = time.perf_counter()
    try:
        fit = smf.mixedlm("angle_error_deg ~ C(method) + C(model)", d, groups=d["participant"]).fit(reml=True)
    except OverBudget:
        return {"mixed_one_variable_s": None, "mixed_note": f"MixedLM stopped after the {budget_s:.0f} s budget"}
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    seconds = time.perf_counter() - t0
    ci = fit.conf_int(alpha=ALPHA)
    effects = []
    for method in sorted(d.method.unique())[1:]:
        k = f"C(method)[T.{method}]"
        effects.append(
            {
                "method": method,
                "estimate": fit.fe_params[k],
                "se": fit.bse_fe[k],
                "ci_low": ci.loc[k, 0],
                "ci_high": ci.loc[k, 1],
                "p": fit.pvalues[k],
            }
        )
    return {
        "mixed_one_variable_s": seconds,
        "mixed_note": f"statsmodels MixedLM default fit (converged: {fit.converged}), {len(d)} trials",
        "mixed": {
            "part": "shape",
            "variable": "angle_error_deg",
            "effects": effects,
            "participant_sd": float(np.sqrt(fit.cov_re.iloc[0, 0])),
            "residual_sd": float(np.sqrt(fit.scale)),
        },
    }


def peak_rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if not np.isfinite(x) else float(x)
    return x


def peer(path, results, mixed_budget):
    t0 = time.perf_counter()
    df = read_trials(path)
    t1 = time.perf_counter()
    participant = participant_level(df)
    t2 = time.perf_counter()
    trial = trial_level(df)
    t3 = time.perf_counter()
    timing = {
        "imports_s": T_IMPORTED - T_START,
        "read_csv_s": t1 - t0,
        "participant_level_s": t2 - t1,
        "trial_level_s": t3 - t2,
        "total_s": t3 - t0,
        # Before the mixed model, which is not part of the headline.
        "peak_rss_mib": peak_rss_mib(),
        "trials": len(df),
    }
    mixed = mixed_one_variable(df, mixed_budget) if mixed_budget > 0 else {}
    timing["mixed_one_variable_s"] = mixed.get("mixed_one_variable_s")
    timing["mixed_note"] = mixed.get("mixed_note", "not run in this repeat")
    if results:
        for level in (participant, trial):
            for key, family in pd.DataFrame(level["comparisons"]).groupby(["part", "variable"]):
                expected = multipletests(family.p.to_numpy(), method="holm")[1]
                if not np.allclose(family.p_holm.to_numpy(), expected, rtol=1e-15, atol=0):
                    sys.exit(f"Holm differs from statsmodels' multipletests for {key}")
        Path(results).write_text(
            json.dumps(jsonable({"participant": participant, "trial": trial, "mixed": mixed.get("mixed")}))
        )
    print(json.dumps(timing))


# --------------------------------------------------------------------------- the bench


def run_measured(argv, stdout, work):
    """Wall seconds and peak RSS (MiB) of one command. The RSS comes from GNU time, not
    from this process's wait4: Linux counts the high-water mark of the memory a child
    was forked from, and this driver holds pandas (~130 MiB), which would floor every
    child's figure there."""
    rss_file = work / "rss.txt"
    t0 = time.perf_counter()
    done = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", str(rss_file), *argv], stdout=stdout)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"{' '.join(map(str, argv))} exited with {done.returncode}")
    return wall, int(rss_file.read_text().split()[-1]) / 1024


def relative(a, b):
    if a is None or b is None:
        return 0.0 if a is None and b is None else float("inf")
    scale_ = max(abs(a), abs(b))
    return 0.0 if scale_ == 0 else abs(a - b) / scale_


FIELDS = {
    "summaries": (("part", "variable", "method"), ["n", "participants", "trials", "estimate", "sd", "ci_low", "ci_high"]),
    "comparisons": (
        ("part", "variable", "a", "b"),
        ["n_a", "n_b", "estimate", "ci_low", "ci_high", "p", "p_holm", "hedges_g"],
    ),
    "omnibus": (("part", "variable"), ["statistic", "df1", "df2", "p"]),
}


def check(diaphane, peer_results, unit, tolerance=1e-6):
    """Every number both report, row by row: the largest relative difference per section
    and field, and every row beyond `tolerance`. p values below 1e-300 are compared as
    equal (both tools round the far tail differently, and no reader acts on them)."""
    worst, beyond = {}, []
    for section, (key, fields) in FIELDS.items():
        ours = {tuple(r[k] for k in key): r for r in diaphane[section] if r.get("model") is None}
        theirs = {tuple(r[k] for k in key): r for r in peer_results[section]}
        if set(ours) != set(theirs):
            beyond.append(f"{unit} {section}: rows differ: {sorted(set(ours) ^ set(theirs))}")
        for k in sorted(set(ours) & set(theirs)):
            for f in fields + (["ci_width"] if "ci_low" in fields else []):
                if f == "ci_width":
                    # The bounds' relative difference hides an error in the quantile
                    # when the estimate is far from 0; the width shows it.
                    a, b = (
                        None if r.get("ci_low") is None else r["ci_high"] - r["ci_low"] for r in (ours[k], theirs[k])
                    )
                else:
                    a, b = ours[k].get(f), theirs[k].get(f)
                if f.startswith("p") and a is not None and b is not None and max(a, b) < 1e-300:
                    continue
                d = relative(a, b)
                if d > worst.get((section, f), (-1.0, None))[0]:
                    worst[(section, f)] = (d, k)
                if d > tolerance:
                    beyond.append(f"{unit} {section} {'/'.join(map(str, k))} {f}: diaphane {a!r}, peer {b!r} (rel {d:.2e})")
    return worst, beyond


def check_mixed(diaphane, mixed, tolerance=1e-6):
    row = next(r for r in diaphane["mixed"] if r["part"] == mixed["part"] and r["variable"] == mixed["variable"])
    out, beyond = 0.0, []
    pairs = [("participant_sd", row["participant_sd"], mixed["participant_sd"]), ("residual_sd", row["residual_sd"], mixed["residual_sd"])]
    ours = {e["method"]: e for e in row["effects"]}
    for e in mixed["effects"]:
        for f in ["estimate", "se", "ci_low", "ci_high", "p"]:
            pairs.append((f"{e['method']} {f}", ours[e["method"]][f], e[f]))
    for name, a, b in pairs:
        if name.endswith(" p") and max(a, b) < 1e-300:
            continue
        d = relative(a, b)
        out = max(out, d)
        if d > tolerance:
            beyond.append(f"mixed shape/angle_error_deg {name}: diaphane {a!r}, peer {b!r} (rel {d:.2e})")
    return out, beyond


def median(xs):
    return float(np.median(xs)) if xs else float("nan")


def bench(args):
    work = Path(tempfile.mkdtemp(prefix="bench-analysis-"))
    try:
        measure(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def measure(args, work):
    binary, csv, repeat = args.bin, args.csv, args.repeat
    me = [sys.executable, str(Path(__file__).resolve()), "peer", csv]
    diaphane_participant = [binary, "analyze", "--format", "json", csv]
    diaphane_trial = [binary, "analyze", "--unit", "trial", "--format", "json", csv]

    # Diaphane must accept the file (it refuses unknown values and missing columns with
    # the line); its JSON is the reference of the check. This also warms the page cache
    # for both tools alike.
    reference = {}
    for unit, argv in [("participant", diaphane_participant), ("trial", diaphane_trial)]:
        path = work / f"diaphane-{unit}.json"
        with open(path, "w") as out:
            run_measured(argv, out, work)
        reference[unit] = json.loads(path.read_text())
    print(
        f"diaphane analyze accepted {csv}: {reference['participant']['trials']} trials, "
        f"{len(reference['participant']['summaries'])} summaries, {len(reference['participant']['comparisons'])} comparisons, "
        f"{len(reference['participant']['omnibus'])} omnibus tests, {len(reference['participant']['mixed'])} mixed models",
        flush=True,
    )

    peer_runs, ours = [], {"participant": [], "trial": []}
    for r in range(repeat):
        # The first repeat also writes the peer's numbers and times the mixed model,
        # both after its timed stages.
        extra = ["--results", str(work / "peer.json"), "--mixed-budget", str(args.mixed_budget)] if r == 0 else []
        out = work / "peer-timing.json"
        with open(out, "w") as f:
            wall, rss = run_measured(me + extra, f, work)
        timing = json.loads(out.read_text())
        timing["process_wall_s"], timing["process_rss_mib"] = wall, rss
        peer_runs.append(timing)
        for unit, argv in [("participant", diaphane_participant), ("trial", diaphane_trial)]:
            ours[unit].append(run_measured(argv, subprocess.DEVNULL, work))
        print(
            f"repeat {r + 1}/{repeat}: peer {timing['total_s']:.2f} s (+{timing['imports_s']:.2f} s imports), "
            f"diaphane {ours['participant'][-1][0]:.2f} s, --unit trial {ours['trial'][-1][0]:.2f} s, "
            f"load {os.getloadavg()[0]:.2f}",
            flush=True,
        )

    def col(key):
        return [t[key] for t in peer_runs if t.get(key) is not None]

    read, part_s, trial_s, total = col("read_csv_s"), col("participant_level_s"), col("trial_level_s"), col("total_s")
    rss = median(col("peak_rss_mib"))
    dp = [w for w, _ in ours["participant"]]
    dt = [w for w, _ in ours["trial"]]
    read_part = [a + b for a, b in zip(read, part_s)]
    read_trial = [a + b for a, b in zip(read, trial_s)]
    mixed_s = peer_runs[0].get("mixed_one_variable_s")

    def row(tool, what, xs, mib):
        lo = f"{min(xs):.3f}" if xs else "–"
        med = f"{median(xs):.3f}" if xs else "–"
        return f"| {tool} | {what} | {med} | {lo} | {mib} |"

    lines = [
        "",
        f"Machine: {os.cpu_count()} logical CPUs (nproc {subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()}), "
        f"{platform.machine()}, {cpu_model()}.",
        f"Peer: Python {platform.python_version()}, numpy {np.__version__}, pandas {pd.__version__}, "
        f"scipy {scipy.__version__}, statsmodels {statsmodels.__version__}. Diaphane: {binary}.",
        f"Command: {args.command or ' '.join(sys.argv)}",
        f"Data: {csv} ({Path(csv).stat().st_size / 2**20:.1f} MiB), {reference['participant']['trials']} trials analysed "
        f"(practice left out), {repeat} repeats, peer and diaphane alternating.",
        "",
        "| tool | what | median s | min s | peak RSS MiB |",
        "|---|---|---:|---:|---:|",
        row("peer", "(a) read_csv + drop practice/excluded", read, "–"),
        row("peer", "(b) participant-level statistics", part_s, "–"),
        row("peer", "(c) trial-level statistics", trial_s, "–"),
        row("peer", "**total (a + b + c)**", total, f"{rss:.0f}"),
        row("peer", "imports (not in the total)", col("imports_s"), "–"),
        # Repeat 1 also fits the mixed model and writes the results: left out here.
        row("peer", "whole process, wall (interpreter + imports + a + b + c; repeats 2…)", col("process_wall_s")[1:], "–"),
        f"| peer | MixedLM, shape angle_error_deg only (not in the total; once) | "
        f"{'–' if mixed_s is None else f'{mixed_s:.3f}'} | – | – |",
        row("diaphane", f"`analyze --format json` (participant level, with its {len(reference['participant']['mixed'])} mixed models)", dp, f"{median([m for _, m in ours['participant']]):.0f}"),
        row("diaphane", f"`analyze --unit trial --format json` (with its {len(reference['trial']['mixed'])} mixed models)", dt, f"{median([m for _, m in ours['trial']]):.0f}"),
        "",
        "| ratio (medians) | value |",
        "|---|---:|",
        f"| peer total (a + b + c) / diaphane participant level | {median(total) / median(dp):.1f}× |",
        f"| peer (a + b) / diaphane participant level (like for like, but the peer fits no mixed model) | {median(read_part) / median(dp):.1f}× |",
        f"| peer (c) / diaphane `--unit trial` | {median(trial_s) / median(dt):.1f}× |",
        f"| peer (a + c) / diaphane `--unit trial` (like for like, but the peer fits no mixed model) | {median(read_trial) / median(dt):.1f}× |",
        "",
        f"Mixed model: {peer_runs[0]['mixed_note']}.",
    ]
    print("\n".join(lines))

    # The check: both computed the same numbers.
    results = json.loads((work / "peer.json").read_text())
    print("\nSanity check, diaphane JSON against the peer (max relative difference per field):\n")
    print("| unit | section | field | max rel diff | at |")
    print("|---|---|---|---:|---|")
    all_beyond = []
    for unit in ["participant", "trial"]:
        worst, beyond = check(reference[unit], results[unit], unit)
        all_beyond += beyond
        for (section, field), (d, k) in sorted(worst.items()):
            print(f"| {unit} | {section} | {field} | {d:.1e} | {'/'.join(map(str, k))} |")
    if results.get("mixed"):
        d, beyond = check_mixed(reference["participant"], results["mixed"])
        all_beyond += beyond
        print(f"| both | mixed (shape angle_error_deg) | effects, SDs | {d:.1e} | |")
        print(
            "\n(MixedLM's default L-BFGS stops where the REML variance ratio is good to ~1e-5;"
            " scripts/reference/analysis-vectors.py fits with BFGS, gtol 1e-12, and agrees with"
            " Diaphane to ~1e-7. The timing above is of the default fit, as an analyst runs it.)"
        )
    if all_beyond:
        print(f"\n{len(all_beyond)} numbers differ by more than 1e-6 relative:")
        for line in all_beyond:
            print(f"- {line}")
    else:
        print("\nEvery number compared agrees within 1e-6 relative.")


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command_name", required=True)
    g = sub.add_parser("generate")
    g.add_argument("--trials", type=int, required=True)
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--out", required=True)
    g.add_argument("--order", choices=["export", "sorted"], default="export")
    q = sub.add_parser("peer")
    q.add_argument("csv")
    q.add_argument("--results")
    q.add_argument("--mixed-budget", type=float, default=0.0)
    b = sub.add_parser("bench")
    b.add_argument("--bin", required=True)
    b.add_argument("--csv", required=True)
    b.add_argument("--repeat", type=int, default=3)
    b.add_argument("--mixed-budget", type=float, default=60.0)
    b.add_argument("--command")
    args = p.parse_args()
    if args.command_name == "generate":
        generate(args.trials, args.seed, args.out, args.order)
    elif args.command_name == "peer":
        peer(args.csv, args.results, args.mixed_budget)
    else:
        bench(args)


if __name__ == "__main__":
    main()
