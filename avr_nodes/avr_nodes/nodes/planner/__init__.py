"""``planner``: the coordinator of the active recognition loop, and the one command a user runs.

Lock-step, per capture stamp: ``avr/episode`` + ``avr/sim/reset`` (first capture) or ``avr/move``
-> ``avr/image`` -> ``avr/features`` -> ``avr/belief`` -> ``avr/termination`` -> (not done)
``avr/next_move`` -> the next ``avr/move``. Each answer must arrive within ``step_timeout`` seconds,
otherwise the episode stops with an error naming the topic that stayed silent; a message on
``avr/errors`` (or an error on ``avr/sim/status``) for the step stops it at once.

Modes: ``recognize`` (the viewpoint_policy node's policy: rl, random or info_gain) and ``train``
(random moves; the collected episodes become the experience base, written through the pipeline).

By default ``main()`` brings up the whole graph in this process (simulator, feature_extractor,
belief_fusion, viewpoint_policy, termination and the planner, each its own Node on one
EventsExecutor through bringup.GraphSpinner); ``--coordinator-only`` runs just the planner against nodes in other processes
(same ROS_DOMAIN_ID). It prints a per-step table as the steps happen, the decision and the number of views,
and writes a PNG per episode (the camera image of each step beside the belief over pose per class, the certainty
curve with the threshold) into a folder of its own per run, named like the run's bag. A failed episode is reported with its reason and the run goes on;
the command exits non-zero if any failed.

Modules: :mod:`.coordinator` (the PlannerNode and its step loop), :mod:`.records` (what it keeps of an
episode, the views' camera images included), :mod:`.outcome` (completed and failed episodes of a run),
:mod:`.report` (console table as the steps happen, and plot), :mod:`.handshake` (the start-up handshake: peers
matched, no second planner), :mod:`.diagnosis` (what a timeout or refusal says about its cause: a flood, who
publishes or subscribes now, a report that may be forged; exercised by ``tools/soak.py --hostile``),
:mod:`.bringup` (the whole graph in one process), :mod:`.arm_layout` (the ``robot`` layout: the simulation
package's stand-in robot behind the viewpoint_driver), :mod:`.cli` (command line, the run, training save).
"""
from .bringup import SimulatorFactory, effective_policy, make_graph_nodes
from .cli import experience_from_results, main, run, save_training
from .coordinator import MODES, PRODUCER, STEP_CHAIN, EpisodeObserver, PlannerNode, StepError
from .outcome import EpisodeList, FailedEpisode
from .records import GraphEpisode, GraphStep
from .report import TABLE_HEADER, StepPrinter, format_row, format_step, plot_episode, print_episode, print_summary

__all__ = [
    "MODES", "PRODUCER", "STEP_CHAIN", "TABLE_HEADER", "EpisodeList", "EpisodeObserver", "FailedEpisode",
    "GraphEpisode", "GraphStep", "PlannerNode", "StepPrinter",
    "SimulatorFactory", "StepError", "effective_policy", "experience_from_results", "format_row", "format_step",
    "main", "make_graph_nodes", "plot_episode", "print_episode", "print_summary", "run", "save_training",
]
