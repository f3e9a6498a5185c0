#!/usr/bin/env python3
"""Reference values for `diaphane analyze --unit participant`, from scipy and statsmodels.

Writes, into study/tests/data/:
  analysis-<name>.csv    datasets of the thesis's design (between-subject in the method,
                         every participant sees every model), in trials.csv's columns;
  analysis-vectors.json  what scipy/statsmodels compute from them at the participant level
                         (t and log-t intervals, Welch and Welch on logs with Holm, Welch's
                         ANOVA) and the linear mixed model value ~ method + model +
                         (1 | participant) by REML (statsmodels MixedLM), for every variable
                         Diaphane summarises: not the signed tilt error, which the CSVs hold
                         but Diaphane reports as |tilt error| only (study/src/analysis).
                         The intervals are scipy's own; the test cuts them to each
                         variable's range as Diaphane does (angles, rates).

Run it with `scripts/reference/make-analysis-vectors.sh` (a venv under target/ with numpy,
pandas, scipy and statsmodels from PyPI); `study/tests/analysis_reference.rs` checks
Diaphane against the JSON. The datasets are seeded, so a rerun writes the same files.
"""

import json
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import scipy
import statsmodels
import statsmodels.formula.api as smf
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.oneway import anova_oneway
from statsmodels.stats.weightstats import CompareMeans, DescrStatsW

OUT = Path(__file__).resolve().parents[2] / "study" / "tests" / "data"
CONFIDENCE = 0.95

SHAPE_VARIABLES = ["angle_error_deg", "abs_tilt_error_deg", "abs_slant_error_deg", "tilt_error_deg", "slant_error_deg"]
# What Diaphane summarises of the shape part: not the signed tilt error (an angle on a
# circle, reported as |tilt error|).
SUMMARISED_SHAPE_VARIABLES = [v for v in SHAPE_VARIABLES if v != "tilt_error_deg"]
RATE_OF_PART = {"depth": "depth_error", "text": "text_error"}
COLUMNS = ["participant", "method", "model", "part", "practice", "excluded", "time_ms"] + SHAPE_VARIABLES + [
    "depth_error",
    "text_error",
]


def simulate(name, seed, methods, per_method, models, trials, drop=0.0, participant_sd=6.0, trial_sd=9.0):
    """One study: each participant sees one method and every model (a Williams row's
    worth), `trials[part]` trials per model, participant effects on every variable."""
    rng = np.random.default_rng(seed)
    method_shift = {m: 4.0 * i for i, m in enumerate(methods)}
    model_shift = {m: 2.0 * i - 3.0 for i, m in enumerate(models)}
    rows = []
    pid = 0
    for m, count in zip(methods, per_method):
        for _ in range(count):
            pid += 1
            u = rng.normal(0.0, participant_sd)
            u_time = rng.normal(0.0, 0.25)
            u_rate = rng.normal(0.0, 0.8)
            for model in models:
                for part, n in trials.items():
                    for _ in range(n):
                        if rng.random() < drop:
                            continue
                        time = float(np.exp(np.log(5000.0) + 0.1 * methods.index(m) + u_time + rng.normal(0.0, 0.45)))
                        row = {
                            "participant": str(pid),
                            "method": m,
                            "model": model,
                            "part": part,
                            "practice": "0",
                            "excluded": "0",
                            "time_ms": round(time, 3),
                        }
                        if part == "shape":
                            base = 25.0 + method_shift[m] + model_shift[model] + u
                            row["angle_error_deg"] = round(abs(base + rng.normal(0.0, trial_sd)), 6)
                            row["abs_tilt_error_deg"] = round(abs(0.8 * base + rng.normal(0.0, trial_sd)), 6)
                            row["abs_slant_error_deg"] = round(abs(0.5 * base + rng.normal(0.0, trial_sd)), 6)
                            row["tilt_error_deg"] = round(rng.normal(u / 3.0, trial_sd), 6)
                            row["slant_error_deg"] = round(rng.normal(2.0 + u / 2.0, trial_sd), 6)
                        else:
                            logit = -0.6 + 0.3 * methods.index(m) + u_rate
                            p = 1.0 / (1.0 + np.exp(-logit))
                            row[RATE_OF_PART[part]] = int(rng.random() < p)
                        rows.append(row)
    df = pd.DataFrame(rows).reindex(columns=COLUMNS)
    return name, df


def t_interval(xs):
    n = len(xs)
    mean = float(np.mean(xs))
    if n < 2:
        return mean, None, None
    sd = float(np.std(xs, ddof=1))
    half = stats.t.ppf((1 + CONFIDENCE) / 2, n - 1) * sd / np.sqrt(n)
    return mean, mean - half, mean + half


def participant_values(df, part, variable):
    """Each participant's value of one variable: its mean, the geometric mean for time."""
    d = df[(df.part == part) & df[variable].notna()]
    if variable == "time_ms":
        g = d.groupby(["method", "participant"])[variable].apply(lambda x: float(np.mean(np.log(x))))
    else:
        g = d.groupby(["method", "participant"])[variable].mean()
    return {m: g.loc[m].to_numpy(dtype=float) for m in sorted(d.method.unique())}


def analyse(df):
    out = {"summaries": [], "comparisons": [], "omnibus": [], "mixed": []}
    for part in ["shape", "depth", "text"]:
        variables = (SUMMARISED_SHAPE_VARIABLES if part == "shape" else [RATE_OF_PART[part]]) + ["time_ms"]
        for variable in variables:
            values = participant_values(df, part, variable)
            log = variable == "time_ms"
            for method, xs in values.items():
                est, lo, hi = t_interval(xs)
                if log:
                    est, lo, hi = np.exp(est), (np.exp(lo) if lo is not None else None), (np.exp(hi) if hi is not None else None)
                out["summaries"].append(
                    {"part": part, "variable": variable, "method": method, "n": len(xs), "estimate": est, "ci_low": lo, "ci_high": hi}
                )
            family = []
            for a, b in combinations(sorted(values), 2):
                xa, xb = values[a], values[b]
                cm = CompareMeans(DescrStatsW(xa), DescrStatsW(xb))
                lo, hi = cm.tconfint_diff(alpha=1 - CONFIDENCE, usevar="unequal")
                p = float(stats.ttest_ind(xa, xb, equal_var=False).pvalue)
                est = float(np.mean(xa) - np.mean(xb))
                if log:
                    est, lo, hi = np.exp(est), np.exp(lo), np.exp(hi)
                family.append(
                    {
                        "part": part,
                        "variable": variable,
                        "a": a,
                        "b": b,
                        "test": "welch-log" if log else "welch",
                        "n_a": len(xa),
                        "n_b": len(xb),
                        "estimate": float(est),
                        "ci_low": float(lo),
                        "ci_high": float(hi),
                        "p": p,
                    }
                )
            holm = multipletests([c["p"] for c in family], method="holm")[1]
            for c, ph in zip(family, holm):
                c["p_holm"] = float(ph)
            out["comparisons"].extend(family)
            groups = [values[m] for m in sorted(values)]
            w = anova_oneway(groups, use_var="unequal", welch_correction=True)
            out["omnibus"].append(
                {
                    "part": part,
                    "variable": variable,
                    "test": "welch-anova-log" if log else "welch-anova",
                    "statistic": float(w.statistic),
                    "df1": float(w.df_num),
                    "df2": float(w.df_denom),
                    "p": float(w.pvalue),
                }
            )
            if variable in RATE_OF_PART.values():
                continue
            d = df[(df.part == part) & df[variable].notna()].copy()
            d["y"] = np.log(d[variable]) if log else d[variable]
            model = smf.mixedlm("y ~ C(method) + C(model)", d, groups=d["participant"])
            # Tight tolerances: BFGS, Nelder-Mead and Powell then agree on the variance
            # components to about 1e-7 (statsmodels' default L-BFGS stops earlier, and
            # fails on some of these data); the best REML likelihood of the two is kept.
            fits = []
            for method, options in [("bfgs", {"gtol": 1e-12}), ("nm", {"xtol": 1e-12, "ftol": 1e-14, "maxiter": 50000})]:
                try:
                    f = model.fit(reml=True, method=method, **options)
                except np.linalg.LinAlgError:
                    continue
                if f.converged:
                    fits.append(f)
            if not fits:
                sys.exit(f"MixedLM did not converge for {part} {variable}")
            fit = max(fits, key=lambda f: f.llf)
            ci = fit.conf_int(alpha=1 - CONFIDENCE)
            reference = sorted(d.method.unique())[0]
            effects = []
            for method in sorted(d.method.unique())[1:]:
                k = f"C(method)[T.{method}]"
                effects.append(
                    {
                        "method": method,
                        "estimate": float(fit.fe_params[k]),
                        "se": float(fit.bse_fe[k]),
                        "ci_low": float(ci.loc[k, 0]),
                        "ci_high": float(ci.loc[k, 1]),
                        "p": float(fit.pvalues[k]),
                    }
                )
            out["mixed"].append(
                {
                    "part": part,
                    "variable": variable,
                    "reference": reference,
                    "log": log,
                    "effects": effects,
                    "participant_sd": float(np.sqrt(fit.cov_re.iloc[0, 0])),
                    "residual_sd": float(np.sqrt(fit.scale)),
                    "n_trials": int(len(d)),
                    "n_participants": int(d.participant.nunique()),
                }
            )
    return out


def main():
    methods = ["classic", "ghosting", "labels-over", "opaque"]
    models = ["adk", "adr1", "gramicidin", "hiv-protease"]
    thesis = {"shape": 4, "depth": 4, "text": 1}
    datasets = [
        simulate("thesis-design", 2018, methods, [8, 8, 8, 8], models, thesis),
        simulate("unbalanced", 7, methods[:3], [5, 9, 6], models, thesis, drop=0.12, participant_sd=10.0),
        simulate("small", 11, ["classic", "opaque"], [3, 4], models[:2], {"shape": 3, "depth": 2, "text": 1}),
    ]
    vectors = {
        "made_by": "scripts/reference/analysis-vectors.py",
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "scipy": scipy.__version__,
        "statsmodels": statsmodels.__version__,
        "confidence": CONFIDENCE,
        "datasets": {},
    }
    for name, df in datasets:
        df.to_csv(OUT / f"analysis-{name}.csv", index=False, lineterminator="\r\n")
        vectors["datasets"][name] = analyse(df)
    (OUT / "analysis-vectors.json").write_text(json.dumps(vectors, indent=1) + "\n")
    print(f"wrote {len(datasets)} datasets and analysis-vectors.json to {OUT}")


if __name__ == "__main__":
    main()
