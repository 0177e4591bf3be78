"""Options of the mission sequencer: the assembly-time model, the ant colony and the
solver limits, plus the names of the solvers, site policies and assembly directions.

SI units (s, m/s); see docs/sequencing.md for the paper mapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from truss_assembly.core.tasks import CLOCKWISE, COUNTER_CLOCKWISE  # noqa: F401 (re-export)

SOLVERS = ("aco", "exact", "greedy", "random", "disassembly")
#: install-site policies of :meth:`~.solver.Sequencer.solve` (``sites=``)
SITE_POLICIES = ("static", "access")
#: tie-breaks of plans with the same sequencer value (``AcoOptions.tie_break``)
TIE_BREAKS = ("execution", "none")
#: at most this many plans of tied value (besides the solver's own) go to the tie-break
MAX_TIED_PLANS = 16
#: assembly strategies of the time model (= ``coordination.strategy`` of the cell)
STRATEGIES = ("serial", "concurrent")


def _require_finite_non_negative(options, names) -> None:
    """ValueError ``"<Class>.<name> must be finite and >= 0, got <value>"`` for the first
    field of ``names`` that is not."""
    for name in names:
        value = getattr(options, name)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{type(options).__name__}.{name} must be finite and >= 0, "
                             f"got {value!r}")


@dataclass(frozen=True)
class TimeModel:
    """Assembly-time model parameters (SI units).

    install_time_s: s, time to install one strut (the serial resource).
    crew_change_s: s, added before an SVE whose crew set differs from the previous SVE's.
    direction_change_s: s, added before an SVE whose direction differs from the previous.
    robot_speed_mps: m/s, mean transfer speed of the default distance estimate.
    transfer_overhead_s: s, fixed time per transfer of the default estimate (release,
        capture, settling); a zero-distance "transfer" costs nothing.
    """

    install_time_s: float = 60.0
    crew_change_s: float = 30.0
    direction_change_s: float = 10.0
    robot_speed_mps: float = 0.05
    transfer_overhead_s: float = 10.0

    def __post_init__(self):
        _require_finite_non_negative(self, ("install_time_s", "crew_change_s",
                                            "direction_change_s", "transfer_overhead_s"))
        if not (math.isfinite(self.robot_speed_mps) and self.robot_speed_mps > 0):
            raise ValueError("TimeModel.robot_speed_mps must be > 0")


@dataclass(frozen=True)
class AcoOptions:
    """ACO parameters (paper section 5 defaults; docs/sequencing.md has their roles).

    ants (m), iterations (N_max), alpha (a), beta (b, omega), gamma (c, S), deposit_w (W),
    evaporation_rho (rho), initial_pheromone (sigma_0): the paper's symbols.
    time_beta: exponent of the time heuristic eta in eq. 2 (0 = the paper's eq. 2).
    elitist_weight: extra deposit of the best-so-far (multiples of W / L_best); 0 = paper.
    seed_with_greedy: start best-so-far from the greedy solution (never worse than greedy;
        the ants' own best is reported separately as ``ants_best_s``).
    local_search_ants: best distinct ants per iteration improved by local search (0 = ACO
        alone).
    local_search_max_sves: no local search on trusses with more SVEs.
    candidates: candidate-list size: an allowed set of more than 2 x candidates SVEs is cut
        to the candidates nearest (centroid distance) to the ant's last SVE; the first SVE
        is chosen from all (0 = always all).
    max_sve_steps: cap on ants * iterations * n_sves (iterations reduced above it).
    lower_level_labels: lower-level beam width B (labels kept per SVE-order prefix; 1 =
        the greedy per-SVE rule); lower_level_max_sves: beam only up to this many SVEs.
    polish_orders: after the last iteration, the exact lower level (the exact solver's
        label search along one fixed SVE order) for this many of the best SVE orders the
        colony decoded, plus the best-so-far's (0 = none: the colony's own answer);
        polish_max_sves: only up to this many SVEs (and only with the lower-level beam,
        ``lower_level_labels`` >= 2).
    tie_break: of the plans whose value ties the best (relative 1e-9: the polished and
        decoded orders of the ACO, the exact solver's optimal orders), ``execution``
        returns the one the caller's execution model predicts to finish first (the
        ``tie_break`` key of :meth:`~.solver.Sequencer.solve`; without a key, the
        solver's own choice), ``none`` the solver's own choice. Why: equally optimal
        orders of the paper case differ by 7 vs 4 make-room moves (2947 vs 2634 s
        predicted).
    stagnation_iterations: stop once this many iterations in a row have not improved the
        best-so-far (the usual ACO stagnation rule; random restarts stop by it too; 0 =
        always N_max iterations, the paper). The iterations before the stop are the same
        as without it (same seed, same random stream), so the answer differs only if a
        later iteration would have improved it.
    access_aware: past the paper (large trusses): judge plume-free access while the ants
        build their orders (:mod:`~.access_guard`, with the ``access`` options of
        :meth:`~.solver.Sequencer.solve`): each candidate step's eq.-2 heuristic is
        multiplied by ``access_factor`` per site it leaves without access, and an order's
        value for the colony (ranking, best-so-far, deposits) is its assembly time +
        ``access_penalty_s`` per such site; the greedy seed picks the step that kills
        fewest sites first. Forces the lower-level beam to 1 and turns the local search
        off (both judge time only). False = the paper's colony, answers unchanged.
    access_factor: eq.-2 factor per site a candidate step leaves without access (0, 1].
    access_penalty_s: s added to an order's value per site without access.
    access_lookahead: (0, 1], eq.-2 factor per unit of *narrowing* a step causes: how many
        free (standoff, corridor) pairs below 16 the sites of the struts still to install
        lose, in units of 16 (steers the ants away from closing in sites before they are
        dead); 0 = off.
    access_stride: the access judge uses every n-th standoff direction and corridor
        direction of the access options (1 = all; a subset is conservative: a site it
        finds accessible is accessible with all of them; larger is cheaper).
    access_peels: peels the ``disassembly`` solver tries (:mod:`~.disassembly`: SVE
        orders that keep sites accessible, differing by their tie-breaks; the plan of
        fewest sites without access, then the shortest assembly time, wins).
    """

    ants: int = 15
    iterations: int = 100
    alpha: float = 1.0
    beta: float = 0.8
    gamma: float = 0.1
    deposit_w: float = 10.0
    evaporation_rho: float = 0.1
    initial_pheromone: float = 1.0
    time_beta: float = 4.0
    elitist_weight: float = 1.0
    seed_with_greedy: bool = True
    local_search_ants: int = 2
    local_search_max_sves: int = 12
    candidates: int = 3
    max_sve_steps: int = 150_000
    lower_level_labels: int = 3
    lower_level_max_sves: int = 12
    polish_orders: int = 8
    polish_max_sves: int = 12
    stagnation_iterations: int = 0
    tie_break: str = "execution"
    access_aware: bool = False
    access_factor: float = 0.001
    access_penalty_s: float = 100_000.0
    access_stride: int = 2
    access_lookahead: float = 0.0
    access_peels: int = 6

    def __post_init__(self):
        if self.tie_break not in TIE_BREAKS:
            raise ValueError(f"AcoOptions.tie_break must be one of {', '.join(TIE_BREAKS)}, "
                             f"got {self.tie_break!r}")
        if self.ants < 1 or self.iterations < 1:
            raise ValueError("AcoOptions: ants and iterations must be >= 1")
        if not 0 <= self.evaporation_rho <= 1:
            raise ValueError("AcoOptions.evaporation_rho must be in [0, 1]")
        if self.initial_pheromone <= 0 or self.deposit_w < 0:
            raise ValueError("AcoOptions: initial_pheromone > 0 and deposit_w >= 0 required")
        _require_finite_non_negative(self, (
            "time_beta", "elitist_weight", "local_search_ants", "local_search_max_sves",
            "candidates", "max_sve_steps", "lower_level_labels", "lower_level_max_sves",
            "polish_orders", "polish_max_sves", "stagnation_iterations",
            "access_penalty_s"))
        if not (math.isfinite(self.access_lookahead) and 0 <= self.access_lookahead <= 1):
            raise ValueError(f"AcoOptions.access_lookahead must be in [0, 1], got "
                             f"{self.access_lookahead!r}")
        if not (math.isfinite(self.access_factor) and 0 < self.access_factor <= 1):
            raise ValueError(f"AcoOptions.access_factor must be in (0, 1], got "
                             f"{self.access_factor!r}")
        for name in ("access_peels", "access_stride"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"AcoOptions.{name} must be an integer >= 1, got {value!r}")

    def iterations_for(self, n_sves: int) -> int:
        """Iterations run on ``n_sves`` SVEs: ``iterations``, capped so that ants x
        iterations x SVEs stays within ``max_sve_steps`` (at least 1)."""
        return max(1, min(self.iterations, self.max_sve_steps // max(1, self.ants * n_sves)))


@dataclass(frozen=True)
class SequencerOptions:
    """Everything the sequencer needs besides the truss and the robots.

    crew: robots each SVE type needs, e.g. ``{"tetrahedron": 2, "pyramid": 3}``
        (stored as a sorted tuple of pairs to stay hashable; pass a dict).
    exact_max_sves: the exact solver refuses larger instances (its cost is exponential).
    exact_max_listed: at most this many optimal SVE orders are listed.
    strategy: ``serial`` (the paper's: one installation at a time) or ``concurrent``
        (beyond the paper, the coordinator's ``coordination.strategy``: an installation
        may start while others are in progress whose sites are at least
        ``concurrent_separation_m`` (m) from its own and whose struts share no node with
        it; starts stay in sequence order). The time model and every solver's objective
        follow it (docs/sequencing.md, "Concurrent assembly").
    transfers_via_start: every move from a strut's site goes through the robot's start
        (:class:`~.costs.ViaStartTransferCost` around the transfer cost): robots that fly
        back to their depot after each installation (``coordination.park_after_installs:
        1``), so a robot's cycle -- not only the installations -- is in the time model.
    """

    crew: tuple = (("pyramid", 3), ("tetrahedron", 2))
    time: TimeModel = field(default_factory=TimeModel)
    aco: AcoOptions = field(default_factory=AcoOptions)
    exact_max_sves: int = 10
    exact_max_listed: int = 1000
    strategy: str = "serial"
    concurrent_separation_m: float = 4.0
    transfers_via_start: bool = False

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ValueError(f"SequencerOptions.strategy must be one of "
                             f"{', '.join(STRATEGIES)}, got {self.strategy!r}")
        _require_finite_non_negative(self, ("concurrent_separation_m",))
        crew = self.crew.items() if isinstance(self.crew, dict) else self.crew
        crew = tuple(sorted((str(k), int(v)) for k, v in crew))
        for k, v in crew:
            if v < 1:
                raise ValueError(f"SequencerOptions.crew[{k}] must be >= 1")
        object.__setattr__(self, "crew", crew)

    def crew_size(self, sve_type: str) -> int:
        for k, v in self.crew:
            if k == sve_type:
                return v
        raise ValueError(f"no crew size for SVE type {sve_type!r} (crew: {dict(self.crew)})")
