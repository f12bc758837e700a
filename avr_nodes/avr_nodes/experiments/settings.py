"""The rows of the experiment's tables: ``Setting`` (a policy and the parameters that differ from the
scenario's), the paper's grids (Deinzer et al., section 6) and the rows to run per scenario."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from avr_nodes.core.policy import POLICY_NAMES as POLICIES
from avr_nodes.core.policy import policy_names
from avr_nodes.core.scenario import BACKGROUNDS
from avr_nodes.core.scenario import SCENARIO_NAMES as SCENARIOS

#: the policies run by default: the paper's planned (rl) and unplanned (random) rows, and the greedy information gain,
#: which the paper does not run (a stronger baseline than random; ``info_gain_cost`` needs an arm: only with --policies)
PAPER_POLICIES = ("rl", "random", "info_gain")

__all__ = [
    "BACKGROUNDS",
    "CUPS_THEORETICAL_MIN_VIEWS",
    "FULL_FIGURES_EIGENSPACES",
    "PAPER_EPISODES_PER_CLASS",
    "PAPER_EXTREME_KERNEL_WIDTHS",
    "PAPER_GAMMAS",
    "PAPER_KERNEL_WIDTHS",
    "PAPER_N_TRAIN_SWEEP",
    "PAPER_POLICIES",
    "POLICIES",
    "SCENARIOS",
    "Setting",
    "dedupe_settings",
    "default_settings",
    "fmt_num",
]

CUPS_THEORETICAL_MIN_VIEWS = 13.0 / 6.0  # paper 6.1.1: 5/6 * 2 + 1/6 * 3

# Paper grids (section 6).
PAPER_GAMMAS = (0.0, 0.5, 1.0)
PAPER_KERNEL_WIDTHS = (2.0, 5.0, 10.0, 20.0, 50.0)
PAPER_EXTREME_KERNEL_WIDTHS = (0.02, 0.05, 500.0, 1000.0)
PAPER_N_TRAIN_SWEEP = (1, 2, 5, 10, 20)
PAPER_EPISODES_PER_CLASS = 250
#: figures' ``--full`` eigenspaces: (N_c, between-class components; None: the scenario's), the paper's N_c = 5 and 20
FULL_FIGURES_EIGENSPACES: tuple[tuple[int | None, int | None], ...] = ((5, 3), (20, None))

#: The values a setting parameter takes: numbers, the reward's name, the background's name.
ParamValue = float | int | str
#: What makes two settings the same run (``Setting.identity``).
Identity = tuple[str, float | None, float | None, int | None, int | None, str | None, str | None,
                 int | None, int | None]


@dataclass(frozen=True)
class Setting:
    """One row of a table: a policy and the parameters that differ from the scenario's defaults.

    ``None`` means "the scenario's value". ``groups`` names the tables/figures the row belongs to
    (it is not part of the identity: one run of a setting serves every table that shows it).
    ``train_seed`` (rl): the seed of the experience base's training episodes (``experiment
    --train-seeds``; None: the scenario's). ``between_class``: of the N_c eigenspace rows, how many follow what
    tells the classes apart (the scenario key ``between_class_components``; figures' ``--full`` N_c = 5 rows).
    """

    policy: str
    gamma: float | None = None
    kernel_width: float | None = None
    n_train: int | None = None
    n_components: int | None = None
    reward: str | None = None
    background: str | None = None
    train_seed: int | None = None
    between_class: int | None = None
    groups: tuple[str, ...] = field(default=(), compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.policy not in POLICIES and self.policy not in policy_names():  # built-in, else a plug-in
            raise ValueError(f"policy must be one of {policy_names()}, got {self.policy!r}")
        if self.gamma is not None and not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {self.gamma}")
        if self.kernel_width is not None and not self.kernel_width > 0.0:
            raise ValueError(f"kernel width D must be > 0, got {self.kernel_width}")
        if self.n_train is not None and self.n_train < 1:
            raise ValueError(f"N_R (training episodes per class) must be >= 1, got {self.n_train}")
        if self.n_components is not None and self.n_components < 1:
            raise ValueError(f"N_c (eigenvectors) must be >= 1, got {self.n_components}")
        if self.background is not None and self.background not in BACKGROUNDS:
            raise ValueError(f"background must be one of {BACKGROUNDS}, got {self.background!r}")
        if self.train_seed is not None and self.train_seed < 0:
            raise ValueError(f"the training seed must be >= 0, got {self.train_seed}")
        if self.between_class is not None and self.between_class < 0:
            raise ValueError(f"between-class components must be >= 0, got {self.between_class}")

    @property
    def identity(self) -> Identity:
        """What makes two settings the same run; baselines ignore the RL-only parameters."""
        if self.policy == "rl":
            return (self.policy, self.gamma, self.kernel_width, self.n_train, self.n_components, self.reward,
                    self.background, self.train_seed, self.between_class)
        return (self.policy, None, None, None, self.n_components, None, self.background, None, self.between_class)

    def params(self) -> dict[str, ParamValue]:
        """The parameters that matter for this policy (None entries dropped)."""
        keys: tuple[str, ...] = ("gamma", "kernel_width", "n_train", "n_components", "between_class", "reward",
                                 "background", "train_seed")
        if self.policy != "rl":
            keys = ("n_components", "between_class", "background")
        return {k: getattr(self, k) for k in keys if getattr(self, k) is not None}

    @property
    def name(self) -> str:
        """``rl`` for the scenario's own setting; ``rl(gamma=0,D=10,...)`` when parameters are set."""
        short = {"gamma": "gamma", "kernel_width": "D", "n_train": "N_R", "n_components": "N_c",
                 "between_class": "B", "reward": "reward", "background": "bg", "train_seed": "base"}
        parts = [f"{short[k]}={fmt_num(v)}" for k, v in self.params().items()]
        return self.policy + (f"({','.join(parts)})" if parts else "")

    def with_groups(self, *groups: str) -> Setting:
        return dataclasses.replace(self, groups=tuple(dict.fromkeys(self.groups + groups)))


def fmt_num(v: object) -> str:
    """A parameter value for a name or a table cell: floats in ``%g`` (``0``, ``0.5``, ``1000``)."""
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def default_settings(scenario: str, *, full: bool = False, policies: Sequence[str] = PAPER_POLICIES,
                     gammas: Sequence[float] | None = None, kernel_widths: Sequence[float] | None = None,
                     n_train: Sequence[int] | None = None,
                     n_components: Sequence[int | tuple[int, int | None]] | None = None,
                     backgrounds: Sequence[str] | None = None, reward: str | None = None,
                     train_seeds: Sequence[int] | None = None) -> list[Setting]:
    """The rows to run. Without ``full`` and without grids: the scenario's own rl setting and the
    baselines (the quick default). ``full``: the paper's grids for the scenario. Explicit grids
    (gammas, kernel widths, N_R, N_c) override the paper's. ``reward`` (figures; ``--set reward=...``): the
    reward of the swept gamma x D rows instead of Table 3's class certainty (entropy rows are Table
    4's). ``train_seeds`` (``--train-seeds``): every rl row once per training seed, each on its own
    experience base (the baselines have none and run once)."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    known = POLICIES if all(p in POLICIES for p in policies) else policy_names()  # plug-ins: entry points
    for p in policies:
        if p not in known:
            raise ValueError(f"--policies entries must be among {known}, got {p!r}")
    rl = "rl" in policies
    baselines = [p for p in policies if p != "rl"]
    sweep = full or any(g is not None for g in (gammas, kernel_widths, n_train, n_components))
    if scenario == "cups":
        out = _cups_settings(rl, baselines, sweep, full, gammas, kernel_widths, n_train)
    elif scenario == "figures":
        out = _figures_settings(rl, baselines, sweep, full, gammas, kernel_widths, n_components, reward)
    else:
        out = _clutter_settings(rl, baselines, sweep, gammas, kernel_widths, backgrounds)
    if train_seeds is not None:
        seeds = [int(t) for t in train_seeds]
        if not seeds or any(t < 0 for t in seeds) or len(set(seeds)) != len(seeds):
            raise ValueError(f"--train-seeds must be distinct integers >= 0, got "
                             f"{list(train_seeds)}")
        out = [dataclasses.replace(s, train_seed=t) for s in out
               for t in (seeds if s.policy == "rl" else [None])]
    return dedupe_settings(out)


def _cups_settings(rl: bool, baselines: Sequence[str], sweep: bool, full: bool, gammas: Sequence[float] | None,
                   kernel_widths: Sequence[float] | None, n_train: Sequence[int] | None) -> list[Setting]:
    """Table 1 (gamma x D), Table 2 (extreme D at gamma 0, ``full``), Fig. 5 (x N_R, when given)."""
    out: list[Setting] = []
    if rl and sweep:
        gs = tuple(gammas) if gammas is not None else PAPER_GAMMAS
        ds = tuple(kernel_widths) if kernel_widths is not None else PAPER_KERNEL_WIDTHS
        for g in gs:
            for d in ds:
                out.append(Setting("rl", gamma=g, kernel_width=d).with_groups("table1"))
        if full and kernel_widths is None:
            for d in PAPER_EXTREME_KERNEL_WIDTHS:
                out.append(Setting("rl", gamma=0.0, kernel_width=d).with_groups("table2"))
        if n_train is not None:
            for nr in n_train:
                for g in gs:
                    for d in ds:
                        out.append(Setting("rl", gamma=g, kernel_width=d, n_train=int(nr)).with_groups("fig5"))
    elif rl:
        out.append(Setting("rl").with_groups("table1"))
    out += [Setting(p).with_groups("table1", "table2") for p in baselines]
    return out


def _figures_settings(rl: bool, baselines: Sequence[str], sweep: bool, full: bool, gammas: Sequence[float] | None,
                      kernel_widths: Sequence[float] | None,
                      n_components: Sequence[int | tuple[int, int | None]] | None,
                      reward: str | None = None) -> list[Setting]:
    """Per N_c: Table 3 (class-certainty reward, gamma x D) and Table 4 (entropy reward, ``full``); ``reward``: the
    gamma x D rows' reward instead of the class certainty (``--set reward=entropy``: Table 4 at every gamma and D).
    ``full`` without ``n_components``: the paper's N_c = 5 and 20 (``FULL_FIGURES_EIGENSPACES``), the N_c = 5 rows with
    three between-class components, named so in every row (``B=3``): five leading eigenvectors do not tell the
    figures apart (one view at chance, docs/results/RESULTS.md); ``--n-components 5,20`` runs the plain rows,
    ``--n-components 5:3`` the N_c = 5 rows of ``--full`` alone (entries ``N`` or ``(N, B)``)."""
    swept = reward or "class_certainty"
    group = "table4" if swept == "entropy" else "table3"
    out: list[Setting] = []
    spaces: tuple[tuple[int | None, int | None], ...] = (
        tuple((int(nc), None) if isinstance(nc, int) else (int(nc[0]), None if nc[1] is None else int(nc[1]))
              for nc in n_components) if n_components is not None
        else (FULL_FIGURES_EIGENSPACES if full else ((None, None),)))
    for nc_, bc in spaces:
        if rl and sweep:
            gs = tuple(gammas) if gammas is not None else PAPER_GAMMAS
            ds = tuple(kernel_widths) if kernel_widths is not None else PAPER_KERNEL_WIDTHS
            for g in gs:
                for d in ds:
                    out.append(Setting("rl", gamma=g, kernel_width=d, n_components=nc_, between_class=bc,
                                       reward=swept).with_groups(group))
            if full:
                for d in (10.0, 20.0):
                    out.append(Setting("rl", gamma=0.0, kernel_width=d, n_components=nc_, between_class=bc,
                                       reward="entropy").with_groups("table4"))
        elif rl:
            out.append(Setting("rl", n_components=nc_, between_class=bc).with_groups("table3"))
        out += [Setting(p, n_components=nc_, between_class=bc).with_groups("table3", "table4") for p in baselines]
    return out


def _clutter_settings(rl: bool, baselines: Sequence[str], sweep: bool, gammas: Sequence[float] | None,
                      kernel_widths: Sequence[float] | None, backgrounds: Sequence[str] | None) -> list[Setting]:
    """Fig. 11: per background the rl setting(s) and the baselines."""
    out: list[Setting] = []
    bgs = tuple(backgrounds) if backgrounds is not None else BACKGROUNDS
    for bg in bgs:
        if rl and sweep:
            cgs: tuple[float | None, ...] = tuple(gammas) if gammas is not None else (None,)
            cds: tuple[float | None, ...] = tuple(kernel_widths) if kernel_widths is not None else (None,)
            for cg in cgs:
                for cd in cds:
                    out.append(Setting("rl", gamma=cg, kernel_width=cd, background=bg).with_groups("fig11"))
        elif rl:
            out.append(Setting("rl", background=bg).with_groups("fig11"))
        out += [Setting(p, background=bg).with_groups("fig11") for p in baselines]
    return out


def dedupe_settings(settings: Iterable[Setting]) -> list[Setting]:
    """One entry per identity, keeping the first order and merging the groups."""
    by_id: dict[Identity, Setting] = {}
    for s in settings:
        if s.identity in by_id:
            by_id[s.identity] = by_id[s.identity].with_groups(*s.groups)
        else:
            by_id[s.identity] = s
    return list(by_id.values())
