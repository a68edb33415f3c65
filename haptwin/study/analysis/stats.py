"""The paper's statistics (§VI), with pingouin.

Per measure: a two-way ANOVA of condition × manipulation type over trials, as the
paper reports it (F(2, 98) …); Games-Howell pairwise tests between conditions within
each manipulation type (the paper's post-hoc for unequal variances); Bonferroni-
corrected pairwise tests between conditions on each participant's mean (repeated
measures: paired). The assumptions that the data break are listed with the results.
TLX: a repeated-measures ANOVA and a Friedman test of raw TLX across conditions.

pingouin renamed columns between releases (``p-unc``/``p_unc``); ``_p`` reads either.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd
import pingouin as pg

from haptwin.study.analysis.dataset import DEFINITIONS, MANIPULATIONS, MEASURES, StudyData
from haptwin.study.analysis.variance import variance_structure

ALPHA = 0.05
_SOURCES = {"condition": "condition", "manipulation": "manipulation", "interaction": None}


def _p(frame: pd.DataFrame | pd.Series, *names: str) -> Any:
    for n in (*names, "p_unc", "p-unc", "pval", "p_corr", "p-corr"):
        if n in frame:
            return frame[n]
    raise KeyError(f"no p-value column among {list(frame.keys())}")


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def cell_means(long: pd.DataFrame, dv: str) -> dict[str, dict[str, dict[str, float | None]]]:
    """condition → manipulation → mean, SE and n of ``dv`` (±2 SE in the figures)."""
    out: dict[str, dict[str, dict[str, float | None]]] = {}
    for (c, m), values in long.groupby(["condition", "manipulation"])[dv]:
        v = values.dropna().to_numpy(dtype=float)
        se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else None
        out.setdefault(str(c), {})[str(m)] = {
            "mean": float(v.mean()) if len(v) else None,
            "se": se,
            "n": int(len(v)),
        }
    return out


def two_way_anova(long: pd.DataFrame, dv: str) -> dict[str, dict[str, float | None]]:
    """Condition, manipulation type and their interaction: F, p, degrees of freedom."""
    data = long.dropna(subset=[dv])
    table = pg.anova(data=data, dv=dv, between=["condition", "manipulation"], detailed=True)
    residual = table[table["Source"] == "Residual"].iloc[0]
    out = {}
    for key, source in (
        ("condition", "condition"),
        ("manipulation", "manipulation"),
        ("interaction", "condition * manipulation"),
    ):
        row = table[table["Source"] == source]
        if row.empty:
            out[key] = {"F": None, "p": None, "df1": None, "df2": None}
            continue
        r = row.iloc[0]
        out[key] = {
            "F": _num(r["F"]),
            "p": _num(_p(r)),
            "df1": _num(r["DF"]),
            "df2": _num(residual["DF"]),
        }
    return out


def games_howell(long: pd.DataFrame, dv: str) -> list[dict[str, Any]]:
    """Pairwise condition differences within each manipulation type (Games-Howell)."""
    rows = []
    for region in MANIPULATIONS:
        data = long[long["manipulation"] == region].dropna(subset=[dv])
        if data["condition"].nunique() < 2:
            continue
        table = pg.pairwise_gameshowell(data=data, dv=dv, between="condition")
        rows += _pairs(region, table, diff=lambda r: r["diff"], p=_p)
    return rows


def _pairs(region: str, table: pd.DataFrame, **values) -> list[dict[str, Any]]:
    """One row per pair of conditions of a pairwise table: the manipulation type, the
    conditions ``A`` and ``B``, and ``values`` (name: the number of a table row)."""
    return [
        {"manipulation": region, "A": r["A"], "B": r["B"]}
        | {name: _num(value(r)) for name, value in values.items()}
        for _, r in table.iterrows()
    ]


def bonferroni(long: pd.DataFrame, dv: str) -> list[dict[str, Any]]:
    """Bonferroni-corrected paired tests between conditions on participant means, per
    manipulation type."""
    rows = []
    for region in MANIPULATIONS:
        data = long[long["manipulation"] == region].dropna(subset=[dv])
        means = data.groupby(["participant", "condition"], as_index=False)[dv].mean()
        complete = means.groupby("participant")["condition"].nunique()
        keep = complete[complete == means["condition"].nunique()].index
        means = means[means["participant"].isin(keep)]
        if means["participant"].nunique() < 2 or means["condition"].nunique() < 2:
            continue
        table = pg.pairwise_tests(
            data=means, dv=dv, within="condition", subject="participant", padjust="bonf"
        )
        rows += _pairs(
            region,
            table,
            T=lambda r: r["T"],
            p_corrected=lambda r: r["p_corr"] if "p_corr" in r else r["p-corr"],
        )
    return rows


#: Fewest values of a cell whose normality is tested (pingouin's Shapiro-Wilk needs more
#: than 3; a study of 3 simulated participants with 1 trial each has 3 per cell).
NORMALITY_MIN = 4


def assumption_notes(long: pd.DataFrame, dv: str) -> list[str]:
    """Where the tests' assumptions are not met, in words."""
    notes = [
        "The two-way ANOVA treats trials as independent observations, as the paper "
        "reports it; trials are repeated within participants, which violates that "
        "assumption (the Bonferroni tests below use participant means, paired).",
        "Games-Howell assumes independent groups; here the groups are the same "
        "participants under each condition (repeated measures).",
    ]
    data = long.dropna(subset=[dv])
    groups = data.groupby(["condition", "manipulation"])[dv]
    if groups.size().min() >= 3 and data[dv].std() > 0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            levene = pg.homoscedasticity(data, dv=dv, group="condition")
        p = _num(levene["pval"].iloc[0])
        if p is not None and p < ALPHA:
            notes.append(f"Variances differ between conditions (Levene p = {p:.3g}).")
        bad, few = [], []
        for (c, m), values in groups:
            v = values.to_numpy(dtype=float)
            if len(v) < NORMALITY_MIN:
                few.append(f"{c}/{m}")
            elif np.ptp(v) > 0:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    w = pg.normality(v)
                pv = _num(w["pval"].iloc[0])
                if pv is not None and pv < ALPHA:
                    bad.append(f"{c}/{m} (p = {pv:.3g})")
        if bad:
            notes.append("Not normally distributed (Shapiro-Wilk): " + ", ".join(bad) + ".")
        if few:
            notes.append(
                f"Normality not checked with fewer than {NORMALITY_MIN} trials in a cell: "
                + ", ".join(few)
                + "."
            )
    else:
        notes.append("Too few trials per cell (< 3) to check normality and variances.")
    return notes


#: What a simulated study's TLX is, wherever it is shown.
SIMULATED_TLX_NOTE = (
    "Placeholder: these TLX responses are simulated, modelled from each simulated "
    "participant's own trials (haptwin's simulated operator feels no workload), not "
    "answered by people. They are not tested for significance."
)


def tlx_tests(tlx: pd.DataFrame) -> dict[str, Any]:
    """Raw TLX across conditions: means, repeated-measures ANOVA and Friedman test.
    Simulated responses (any row's ``simulated``) are a placeholder: means only, no test
    (``placeholder`` is then True)."""
    if tlx.empty:
        return {
            "n": 0,
            "means": {},
            "rm_anova": None,
            "friedman": None,
            "placeholder": False,
            "notes": ["No TLX."],
        }
    placeholder = "simulated" in tlx.columns and bool(tlx["simulated"].astype(bool).any())
    means = {
        str(c): {
            "mean": float(v.mean()),
            "se": float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else None,
            "n": int(len(v)),
        }
        for c, v in tlx.groupby("condition")["raw"]
    }
    complete = tlx.groupby("participant")["condition"].nunique()
    keep = complete[complete == tlx["condition"].nunique()].index
    data = tlx[tlx["participant"].isin(keep)]
    out: dict[str, Any] = {
        "n": int(len(keep)),
        "means": means,
        "rm_anova": None,
        "friedman": None,
        "placeholder": placeholder,
        "notes": [],
    }
    if placeholder:
        out["notes"].append(SIMULATED_TLX_NOTE)
    elif len(keep) >= 3 and data["condition"].nunique() >= 2 and data["raw"].std() > 0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rm = pg.rm_anova(data=data, dv="raw", within="condition", subject="participant")
            fr = pg.friedman(data=data, dv="raw", within="condition", subject="participant")
        out["rm_anova"] = {
            "F": _num(rm["F"].iloc[0]),
            "p": _num(_p(rm).iloc[0]),
            "df1": _num(rm["ddof1"].iloc[0]),
            "df2": _num(rm["ddof2"].iloc[0]),
        }
        out["friedman"] = {"Q": _num(fr["Q"].iloc[0]), "p": _num(_p(fr).iloc[0])}
        if len(keep) < 10:
            out["notes"].append(
                f"{len(keep)} participants: the ANOVA's normality assumption cannot be "
                "checked meaningfully; the Friedman test does not need it."
            )
    else:
        out["notes"].append("Too few complete TLX sets for a test (need 3 participants).")
    return out


def analyse(data: StudyData) -> dict[str, Any]:
    """Every table of the report, as plain data."""
    result: dict[str, Any] = {
        "study": data.study["name"],
        "participants": int(len(data.participants)),
        "completed_trials": int(len(data.trials)),
        "aborted_trials": int(len(data.aborted)),
        "measures": {},
    }
    for key in MEASURES:
        long = data.long
        usable = long.dropna(subset=[key])
        entry: dict[str, Any] = {"definition": DEFINITIONS[key], "means": cell_means(long, key)}
        if usable["condition"].nunique() >= 2 and len(usable) > 2 * 3:
            entry["anova"] = two_way_anova(long, key)
            entry["games_howell"] = games_howell(long, key)
            entry["bonferroni"] = bonferroni(long, key)
            entry["notes"] = assumption_notes(long, key)
        else:
            entry["anova"], entry["games_howell"], entry["bonferroni"] = None, [], []
            entry["notes"] = ["Too few completed trials for the tests."]
        column = data.trials.get(f"{key}_all")  # missing when no trial was completed
        whole = pd.to_numeric(column, errors="coerce") if column is not None else None
        entry["condition_means"] = (
            {str(c): _num(v.mean()) for c, v in whole.groupby(data.trials["condition"])}
            if whole is not None and len(whole)
            else {}
        )
        result["measures"][key] = entry
    result["manipulation"] = DEFINITIONS["manipulation"]
    result["variance"] = variance_structure(data.trials)
    result["tlx"] = tlx_tests(data.tlx)
    return result
