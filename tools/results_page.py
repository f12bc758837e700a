"""The generated tables of docs/results/RESULTS.md, built from the stored runs (issue 27, item 7).

Usage: ``python tools/results_page.py [--check] [--page PATH] [--results DIR]``.

The page holds blocks ``<!-- generated: NAME -->`` ... ``<!-- end -->``; this script replaces each
block's body by the table ``NAME`` computed from the run folders under ``--results`` (default
docs/results), and with ``--check`` writes nothing and exits 1 naming every block that differs from
what the runs give (``tests/experiments/test_results_page.py`` runs the check). Text outside the
blocks is left as it is.

The blocks:

- ``runs``: every stored run folder (a ``summary.json``): scenario, seeds and their role, episodes,
  the commit and dirty flag it recorded, and whether it keeps per-episode records. A folder without
  ``episodes.jsonl`` is listed as "not regenerable: no per-episode records": its numbers cannot be
  recomputed here.
- ``rates``: per setting of every folder with records, the rates at t = 1, 2, T_max with Wilson 95 %
  intervals, the mean views with their interval, the undecided episodes and the wrong decisions at
  the threshold, all computed from ``episodes.jsonl`` (``experiments.statistics`` /
  ``experiments.intervals``), never read from the summary; the build fails when the summary's rates
  disagree with its records.
- ``rl_against_baselines``: the paired differences of every rl setting against random and info_gain
  on the same episodes (runs of one scenario, seed and parameters are paired across folders), and
  what they say: "rl better", "no measured difference" or "rl worse" - where rl does not beat
  info_gain, the page says so.
- ``status``: per paper table (``PAPER_TABLES``), the paper's numbers, the runs of the shipped
  defaults on a held-out seed (no ``--set``, today's scenario file), the runs of other settings
  (which keys differ), and whether the comparison is like for like (each departure named).
- ``departures``: the departures from the paper, whether the shipped scenarios use them (read from
  their files and the code's defaults), and the measured effect: a paired difference from two stored
  runs with records that differ in that key alone, else "not measured with intervals yet"."""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "avr_nodes"))

from avr_nodes.core import features  # noqa: E402
from avr_nodes.core.scenario import SCENARIO_NAMES, Scenario  # noqa: E402
from avr_nodes.experiments.intervals import calibration, compare_settings, record_intervals  # noqa: E402
from avr_nodes.experiments.provenance import EPISODES_FILE, read_episodes  # noqa: E402
from avr_nodes.experiments.records import EpisodeRecord  # noqa: E402
from avr_nodes.experiments.statistics import summarize  # noqa: E402

RESULTS = ROOT / "docs" / "results"
PAGE = RESULTS / "RESULTS.md"
BLOCK = re.compile(r"(<!-- generated: (?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- end -->)", re.S)
NOT_REGENERABLE = "not regenerable: no per-episode records"
NOT_MEASURED = "not measured with intervals yet"
#: a summary's rate and the one recomputed from its records may differ by this at most (JSON floats
#: read back)
AGREE = 1e-9


class RunsDisagree(ValueError):
    """A stored summary's numbers are not those of its own per-episode records."""


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100.0 * v:.1f}"


def _rate(v: float | None, ci: Sequence[float] | None) -> str:
    return _pct(v) + ("" if not ci else f" [{_pct(ci[0])}, {_pct(ci[1])}]")


def _diff(d: dict[str, Any]) -> str:
    lo, hi = d["ci95"]
    text = f"{100 * d['difference']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"
    return text if d["measured"] else f"no measured difference ({text})"


class Run:
    """One stored run folder: its summary and (when kept) its per-episode records by setting."""

    def __init__(self, folder: Path, results: Path) -> None:
        self.folder = folder
        self.name = folder.relative_to(results).as_posix()
        self.summary: dict[str, Any] = json.loads((folder / "summary.json").read_text())
        self.records: dict[str, list[EpisodeRecord]] | None = None
        self.records_version: int | None = None
        if (folder / EPISODES_FILE).is_file():
            head, self.records = read_episodes(folder / EPISODES_FILE)
            self.records_version = int(head["format_version"])

    @property
    def t_max(self) -> int:
        return int(self.summary["t_max"])

    @property
    def threshold(self) -> float:
        return float(self.summary["certainty_threshold"])

    def parameters(self) -> dict[str, Any]:
        return dict((self.summary.get("config") or {}).get("parameters") or {})

    def check(self) -> None:
        """RunsDisagree when a setting's stored rates or undecided count are not those of its
        records."""
        assert self.records is not None
        k = len(self.summary["class_names"])
        for name, entry in self.summary["policies"].items():
            if name not in self.records:
                if "pooled" in entry.get("groups", []) or "over_bases" in entry:
                    continue
                raise RunsDisagree(f"{self.name}: setting {name} has no records in {EPISODES_FILE}")
            again = summarize(self.records[name], self.threshold, k)
            same = all(abs(a - b) <= AGREE for a, b in zip(again["rate_at_t"], entry["rate_at_t"]))
            if not same or again["undecided"] != entry["undecided"]:
                raise RunsDisagree(
                    f"{self.name}: the summary's {name} (rates {entry['rate_at_t']}, undecided "
                    f"{entry['undecided']}) is not what its records give ({again['rate_at_t']}, "
                    f"{again['undecided']}): rerun the experiment or restore the folder"
                )


def find_runs(results: Path = RESULTS) -> list[Run]:
    """Every folder under ``results`` with a summary.json, in path order."""
    return [Run(p.parent, results) for p in sorted(results.rglob("summary.json"))]


def block_runs(runs: Sequence[Run]) -> list[str]:
    out = [
        "| run folder | scenario | eval seed | training seeds | seed role | episodes per class | "
        "settings | commit "
        "| dirty | per-episode records |",
        "|---|---|---:|---|---|---:|---:|---|---|---|",
    ]
    for r in runs:
        s, prov = r.summary, r.summary.get("provenance") or {}
        commit = prov.get("commit")
        dirty = "not recorded" if prov.get("dirty") is None else ("yes" if prov["dirty"] else "no")
        seeds = (
            ", ".join(str(t) for t in s["train_seeds"]) if "train_seeds" in s else "not recorded"
        )
        records = (
            f"`{EPISODES_FILE}` (format {r.records_version})"
            if r.records is not None
            else NOT_REGENERABLE
        )
        out.append(
            f"| `{r.name}/` | {s['scenario']} | {s['seed']} | {seeds} | "
            f"{s.get('seed_role', 'not recorded')} "
            f"| {s['episodes_per_class']} | {len(s['policies'])} | "
            f"{'not recorded' if not commit else commit[:9]} | {dirty} | {records} |"
        )
    return out


def block_rates(runs: Sequence[Run]) -> list[str]:
    out = [
        "| run folder | setting | episodes | rate t=1 [95 % CI] | rate t=2 [95 % CI] | rate "
        "t=T_max [95 % CI] | "
        "μ_VP decided [95 % CI] | undecided | wrong at certainty ≥ threshold [95 % CI] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in runs:
        if r.records is None:
            continue
        r.check()
        k = len(r.summary["class_names"])
        for name, recs in r.records.items():
            e = summarize(recs, r.threshold, k)
            ci = record_intervals(recs)
            cal = calibration(recs, r.threshold)
            views = (
                "-"
                if e["mean_views"] is None
                else f"{e['mean_views']:.2f}"
                + (
                    ""
                    if not e["mean_views_ci95"] or e["mean_views_ci95"][0] is None
                    else f" [{e['mean_views_ci95'][0]:.2f}, {e['mean_views_ci95'][1]:.2f}]"
                )
            )
            wrong_rate = _rate(cal["wrong_at_decision"], cal["wrong_at_decision_ci95"])
            wrong = "-" if cal["wrong_at_decision"] is None else f"{wrong_rate} of {cal['decided']}"
            rates = [_rate(e["rate_at_t"][t - 1], ci[t - 1]) for t in (1, min(2, r.t_max), r.t_max)]
            out.append(
                f"| `{r.name}/` | {name} | {e['episodes']} | "
                + " | ".join(rates)
                + f" | {views} | {e['undecided']} | {wrong} |"
            )
    return out


def _paired_groups(runs: Sequence[Run]) -> list[list[Run]]:
    """Runs with records of one scenario, seed and scenario parameters (the same episodes), in path
    order."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        if r.records is not None:
            key = json.dumps(
                [r.summary["scenario"], r.summary["seed"], r.parameters()],
                sort_keys=True,
                default=str,
            )
            groups.setdefault(key, []).append(r)
    return list(groups.values())


def _verdict(d: dict[str, Any], base: str) -> str:
    if not d["measured"]:
        return "no measured difference"
    return "rl better" if d["difference"] > 0 else f"**rl worse: {base} better**"


def _pooled_records(r: Run, name: str) -> list[EpisodeRecord]:
    """The records of every training base of the row ``name`` (its bases' entries say ``base_of``)."""
    return [x for n, e in r.summary["policies"].items() if e.get("base_of") == name
            for x in (r.records or {}).get(n, [])]


#: the setting keys under which a baseline row ran the same views as an rl row (its eigenspace, its background)
CONDITIONS = ("n_components", "between_class", "background")


def _same_conditions(r: Run, name: str, rb: Run, nb: str) -> bool:
    """Whether row ``nb`` of ``rb`` ran under the conditions of row ``name`` of ``r`` (``CONDITIONS``): only such
    rows are paired (an N_c = 20 rl row is not compared with an N_c = 5 baseline)."""
    sa = r.summary["policies"].get(name, {}).get("setting", {})
    sb = rb.summary["policies"].get(nb, {}).get("setting", {})
    return all(sa.get(k) == sb.get(k) for k in CONDITIONS)


def block_rl_against_baselines(runs: Sequence[Run]) -> list[str]:
    out = [
        "| runs | rl setting | against | pairs | rate t=2, points [95 % CI] | rate t=T_max, points "
        "[95 % CI] | "
        "at t=2 |",
        "|---|---|---|---:|---:|---:|---|",
    ]
    for group in _paired_groups(runs):
        named = [(r, n, recs) for r in group for n, recs in (r.records or {}).items()]
        named += [(r, n, _pooled_records(r, n)) for r in group for n, e in r.summary["policies"].items()
                  if "over_bases" in e]  # a row of several training bases: all its bases' episodes
        policy = {(r.name, n): r.summary["policies"].get(n, {}).get("policy") for r, n, _ in named}
        for r, n, recs in named:
            if policy[(r.name, n)] != "rl" or "base_of" in r.summary["policies"].get(n, {}):
                continue
            for base in ("random", "info_gain"):
                for rb, nb, recs_b in named:
                    if policy[(rb.name, nb)] != base or not _same_conditions(r, n, rb, nb):
                        continue
                    c = compare_settings(recs, recs_b, r.threshold)
                    if not c["pairs"]:
                        continue
                    where = f"`{r.name}/`" + ("" if rb is r else f" + `{rb.name}/`")
                    d2, dt = c["rate_at_t"][min(2, r.t_max) - 1], c["rate_at_t"][r.t_max - 1]
                    out.append(
                        f"| {where} | {n} | {nb} | {c['pairs']} | {_diff(d2)} | {_diff(dt)} | "
                        f"{_verdict(d2, base)} |"
                    )
    return out


#: The departures from the paper: (name, the scenario key or code constant, what it changes, the
#: paper's, a function of the shipped scenario that says whether it uses it, older runs without
#: records that hint at it).
Departure = tuple[str, str, str, str, Callable[[Scenario], bool], str]
DEPARTURES: tuple[Departure, ...] = (
    (
        "pessimistic prior pair of Q-hat",
        "q_prior_weight",
        "adds one pessimistic pseudo-pair to the kernel mean of Eq. 22",
        "none (Eq. 22 exactly)",
        lambda s: s.q_prior_weight > 0,
        "",
    ),
    (
        "training returns run to T_max",
        "train_returns: t_max",
        "training episodes continue past the class certainty; every move of T_max views is stored",
        "training ends at the class certainty (sections 2, 6.2)",
        lambda s: s.train_returns == "t_max",
        "`cups_table1_scale10_terminal/` against `cups_table1_scale10/`",
    ),
    (
        "goal-value padding",
        "train_returns: terminal",
        "after the terminal view each remaining step up to T_max earns the reward's goal value (1 "
        "for the certainty "
        "rewards)",
        "not stated (the episode ends)",
        lambda s: s.train_returns == "terminal",
        "",
    ),
    (
        "returns counted by their shortfall",
        "train_returns: terminal_shortfall",
        "ends at the certainty; each reward counts as r - goal, 0 after the terminal view",
        "no such rule",
        lambda s: s.train_returns == "terminal_shortfall",
        "`figures_table3_nc20_shortfall/` against `figures_table3_nc20/`",
    ),
    (
        "D in tenths of a nat (a unit of D)",
        "ekl_distance_scale",
        "Eq. 31 sees the extended KL distances in units of 1/c nat (c = 10: the paper's D range 2..50 works; a "
        "shipped D of 10 c means the kernel of D = 10 nats before)",
        "D's unit not stated (c = 1: nats)",
        lambda s: s.ekl_distance_scale != 1.0,
        "`cups_table1_scale10/` against `cups_full_250/`",
    ),
    (
        "clipped Eq. 4 block distances",
        "core.features DEFAULT_DISTANCE_FLOOR / CAP",
        f"each wavelet block distance clipped to [{features.DEFAULT_DISTANCE_FLOOR:g}, "
        f"{features.DEFAULT_DISTANCE_CAP:g}] before the geometric mean",
        "no clipping",
        lambda s: s.features == "wavelet",
        "tools/quality/README.md (objects10, one view)",
    ),
    (
        "calibrated Gibbs μ",
        "gibbs_mu",
        "Eq. 5's μ calibrated on labelled training views (0: at run time; else the value a "
        "calibration gave)",
        "a μ, not how it was chosen",
        lambda s: s.likelihood == "gibbs",
        "`clutter/mu_calibration_grid*.json`",
    ),
)


def _rows_with_records(r: Run) -> dict[str, list[EpisodeRecord]]:
    """A run's rl rows with their records: a row of several training bases pooled (its bases' entries
    left out), else each row's own."""
    out: dict[str, list[EpisodeRecord]] = {}
    for n, e in r.summary["policies"].items():
        if e.get("policy") != "rl" or "base_of" in e:
            continue
        recs = _pooled_records(r, n) if "over_bases" in e else (r.records or {}).get(n, [])
        if recs:
            out[n] = list(recs)
    return out


def _effect(runs: Sequence[Run], key: str) -> str:
    """The paired differences at t=2 of every two runs with records that differ in the scenario key
    ``key`` alone (with ``key: value``, the first of them at that value), one per rl row both ran
    (a row of several bases with all their episodes), or NOT_MEASURED."""
    param = key.split(":")[0].strip()
    found: list[str] = []
    for group_a in _paired_groups(runs):
        for group_b in _paired_groups(runs):
            a, b = group_a[0], group_b[0]
            if (
                a is b
                or a.summary["scenario"] != b.summary["scenario"]
                or a.summary["seed"] != b.summary["seed"]
            ):
                continue
            pa, pb = a.parameters(), b.parameters()
            differ = {k for k in set(pa) | set(pb) if pa.get(k) != pb.get(k)}
            if differ != {param} or (":" in key and pa.get(param) != key.split(":")[1].strip()):
                continue
            if ":" not in key and a.name > b.name:  # each pair of runs once (b - a is the negative of a - b)
                continue
            rows_a, rows_b = _rows_with_records(a), _rows_with_records(b)
            for n in sorted(set(rows_a) & set(rows_b)):
                c = compare_settings(rows_a[n], rows_b[n], a.threshold)
                d = c["rate_at_t"][min(2, a.t_max) - 1]
                found.append(
                    f"{_diff(d)} points at t=2 ({n}, `{a.name}/` {param}={pa.get(param)} against "
                    f"`{b.name}/` {pb.get(param)}, {c['pairs']} pairs)"
                )
    return "<br>".join(found) if found else NOT_MEASURED


def block_departures(runs: Sequence[Run]) -> list[str]:
    shipped = {n: Scenario.load(n) for n in SCENARIO_NAMES}
    out = [
        "| departure | key | what it changes | the paper | shipped scenarios using it (default) | "
        "measured effect |",
        "|---|---|---|---|---|---|",
    ]
    for name, key, what, paper, uses, hint in DEPARTURES:
        users = [n for n, s in shipped.items() if uses(s)]
        default = ("default in " + ", ".join(users)) if users else "not a default (opt-in)"
        effect = _effect(runs, key)
        if effect == NOT_MEASURED and hint:
            effect += f"; older runs without per-episode records: {hint}"
        out.append(f"| {name} | `{key}` | {what} | {paper} | {default} | {effect} |")
    return out


#: The paper's tables: (label, scenario, table group, which rl rows belong to it (their setting),
#: the paper's numbers, transcribed from /work/shared/paper: the range of the planned rows' rate at
#: t = 2 and the unplanned row).
PaperTable = tuple[str, str, str, Callable[[dict[str, Any]], bool], str]
PAPER_TABLES: tuple[PaperTable, ...] = (
    ("Table 1: cups, γ × D", "cups", "table1", lambda st: True,
     "planned 91.6-94.4 % at t = 2 (15 cells), μ_VP 2.20-2.27; unplanned 59.7 %"),
    ("Fig. 5: cups, μ_VP against N_R", "cups", "fig5", lambda st: True,
     "μ_VP (the mean over D 2..50) falls with N_R = 1..20 towards the theoretical minimum 2.17 (a plot, no table)"),
    ("Table 2: cups, extreme D, γ = 0", "cups", "table2", lambda st: True,
     "planned 56.2-82.2 % at t = 2 (D 0.02, 0.05, 500, 1000); unplanned 59.7 %"),
    ("Table 3: figures, N_c = 5", "figures", "table3", lambda st: st.get("n_components") == 5,
     "planned 64.3-78.3 % at t = 2 (15 cells); unplanned 64.8 %; one view 40.6-46.8 %"),
    ("Table 3: figures, N_c = 20", "figures", "table3",
     lambda st: st.get("n_components") in (None, 20),
     "planned 64.9-78.5 % at t = 2 (15 cells); unplanned 66.2 %; one view 41.6-47.9 %"),
    ("Table 4: figures, entropy reward, N_c = 5", "figures", "table4",
     lambda st: st.get("n_components") == 5 and st.get("reward") == "entropy",
     "planned 76.8-78.0 % at t = 2 (D 10, 20); unplanned 64.8 %"),
)
#: scenario parameters that do not make two runs' settings differ (the seeds have a column of their own)
_SEED_KEYS = ("seed", "train_seed")


def _table_rows(r: Run, group: str, selects: Callable[[dict[str, Any]], bool]) -> dict[str, list[EpisodeRecord]]:
    """The rl rows of one paper table in a run, each with its records (``_rows_with_records``: a row of
    several training bases with the records of all its bases), from ``episodes.jsonl`` alone."""
    pols = r.summary["policies"]
    return {n: recs for n, recs in _rows_with_records(r).items()
            if group in pols[n].get("groups", []) and selects(pols[n].get("setting", {}))}


def _baseline(r: Run, policy: str, rows: dict[str, list[EpisodeRecord]]) -> str:
    """The run's ``policy`` row under the conditions of the table's rows (N_c, between-class), or ''."""
    assert r.records is not None
    first = next(iter(rows))
    for name, e in r.summary["policies"].items():
        if e.get("policy") == policy and name in r.records and _same_conditions(r, first, r, name):
            recs = r.records[name]
            ci = record_intervals(recs)[min(2, r.t_max) - 1]
            return f"{policy} {_rate(summarize(recs, r.threshold, len(r.summary['class_names']))['rate_at_t'][min(2, r.t_max) - 1], ci)}"
    return ""


def _table_status(r: Run, rows: dict[str, list[EpisodeRecord]]) -> str:
    """One run's rows of a paper table: the range of the rate at t = 2 over the rows, the lowest
    lower interval bound, the undecided, the baselines; all from the records."""
    k = len(r.summary["class_names"])
    t2 = min(2, r.t_max) - 1
    stats = [(summarize(recs, r.threshold, k), record_intervals(recs)[t2], len(recs)) for recs in rows.values()]
    rates = [e["rate_at_t"][t2] for e, _, _ in stats]
    low = min(ci[0] for _, ci, _ in stats if ci)
    undecided = max(e["undecided"] / n for e, _, n in stats)
    bases = len(r.summary.get("train_seeds") or []) or 1
    where = (f"`{r.name}/` ({r.summary.get('seed_role', 'seed role not recorded')} seed {r.summary['seed']}, "
             f"{r.summary['episodes_per_class']} per class, {bases} base{'s' if bases > 1 else ''}): ")
    if len(stats) == 1:
        rate = f"{_rate(rates[0], stats[0][1])} % at t = 2 (1 row)"
    else:
        rate = (f"{_pct(min(rates))}-{_pct(max(rates))} % at t = 2 over {len(rows)} rows (lowest 95 % bound "
                f"{_pct(low)} %)")
    views = [e["mean_views"] for e, _, _ in stats if e["mean_views"] is not None]
    mu = "" if not views else (f", μ_VP {min(views):.2f}" if len(views) == 1 else
                               f", μ_VP {min(views):.2f}-{max(views):.2f}")
    text = where + rate + mu + f", undecided ≤ {_pct(undecided)} %"
    base = [b for b in (_baseline(r, p, rows) for p in ("random", "info_gain")) if b]
    return text + ("; " + ", ".join(base) if base else "")


def _differs(r: Run) -> dict[str, Any]:
    """The scenario parameters in which a run differs from today's shipped scenario of its name
    (the seeds aside); {"scenario": name} for a scenario that is not shipped."""
    name = r.summary["scenario"]
    if name not in SCENARIO_NAMES:
        return {"scenario": name}
    shipped = Scenario.load(name).to_params()
    have = r.parameters()
    return {k: have.get(k) for k in sorted(set(shipped) | set(have))
            if k not in _SEED_KEYS and have.get(k) != shipped.get(k)}


def _departures_of(r: Run, rows: dict[str, list[EpisodeRecord]]) -> list[str]:
    """The departures from the paper a run's rows make: the DEPARTURES its scenario uses, the
    between-class rows, fewer episodes than the paper's 250 per class."""
    out: list[str] = []
    try:
        scenario: Scenario | None = Scenario.load(r.summary["scenario"]).replace(
            **{k: v for k, v in r.parameters().items() if k != "name"})
    except (TypeError, ValueError, FileNotFoundError):
        scenario = None
    if scenario is not None:
        out += [name for name, _, _, _, uses, _ in DEPARTURES if uses(scenario)]
    between = {r.summary["policies"][n].get("setting", {}).get("between_class") for n in rows} - {None}
    if between:
        out.append(f"{'/'.join(str(b) for b in sorted(between))} of the N_c rows between-class directions")
    if int(r.summary["episodes_per_class"]) < 250:
        out.append(f"{r.summary['episodes_per_class']} episodes per class, not 250")
    return out


def block_status(runs: Sequence[Run]) -> list[str]:
    out = [
        "| paper table | the paper | shipped defaults (no --set, held-out seed) | other settings "
        "(with records) | like for like? |",
        "|---|---|---|---|---|",
    ]
    for label, scenario, group, selects, paper in PAPER_TABLES:
        shipped, other, like = [], [], []
        for r in runs:
            if r.records is None or r.summary["scenario"] != scenario:
                continue
            rows = _table_rows(r, group, selects)
            if not rows:
                continue
            differs = _differs(r)
            overrides = (r.summary.get("config") or {}).get("overrides") or {}
            if not differs and not overrides and r.summary.get("seed_role") == "held-out":
                shipped.append(_table_status(r, rows))
                deps = _departures_of(r, rows)
                like.append(f"`{r.name}/`: " + ("yes" if not deps else "no: " + "; ".join(deps)))
            else:
                why = ", ".join(f"{k}={v}" for k, v in {**differs, **overrides}.items()) or "today's defaults"
                other.append(_table_status(r, rows) + f" [{why}]")
        old = sum(1 for r in runs if r.records is None and r.summary["scenario"] == scenario and any(
            group in e.get("groups", []) for e in r.summary["policies"].values()))
        if old:
            other.append(f"{old} older run folder(s) without records (`runs` above)")
        out.append(f"| {label} | {paper} | {'<br>'.join(shipped) or 'not run yet'} | "
                   f"{'<br>'.join(other) or '-'} | {'<br>'.join(like) or '-'} |")
    return out


BLOCKS: dict[str, Callable[[Sequence[Run]], list[str]]] = {
    "runs": block_runs,
    "rates": block_rates,
    "rl_against_baselines": block_rl_against_baselines,
    "departures": block_departures,
    "status": block_status,
}


def build(page_text: str, runs: Sequence[Run]) -> tuple[str, list[str]]:
    """The page with every generated block rebuilt from ``runs``, and the names of the blocks that
    changed; ValueError for a block of an unknown name."""
    changed: list[str] = []

    def replace(m: re.Match[str]) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise ValueError(f"RESULTS.md: generated block {name!r} is none of {', '.join(BLOCKS)}")
        body = "\n".join(BLOCKS[name](runs)) + "\n"
        if body != m.group("body"):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(replace, page_text), changed


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--page", type=Path, default=PAGE)
    p.add_argument("--results", type=Path, default=RESULTS)
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 when a block differs from the runs",
    )
    args = p.parse_args(argv)
    text = args.page.read_text(encoding="utf-8")
    try:
        new, changed = build(text, find_runs(args.results))
    except (RunsDisagree, ValueError) as exc:
        print(f"results_page: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if changed:
            print(
                f"results_page: {args.page}: block(s) {', '.join(changed)} differ from the stored "
                "runs; rebuild "
                "with: python tools/results_page.py",
                file=sys.stderr,
            )
            return 1
        return 0
    if changed:
        tmp = args.page.with_name(args.page.name + ".tmp")
        tmp.write_text(new, encoding="utf-8")
        tmp.replace(args.page)
    print(
        f"results_page: {len(changed)} block(s) rebuilt"
        + (f": {', '.join(changed)}" if changed else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
