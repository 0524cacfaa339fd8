"""The fault injector with fake process handles: what fires when, what heals, in what order."""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.launch.faults import Injector, Network, parse
from schemas.scenario import Fault
from swarm.evidence.notices import describe


@dataclass
class FakeProc:
    ident: str
    calls: list[str]
    expected_exit: bool = False
    is_started: bool = True
    has_net: bool = True

    def started(self) -> bool:
        return self.is_started

    def kill(self) -> None:
        self.calls.append(f"kill {self.ident}")

    def freeze(self) -> None:
        self.calls.append(f"freeze {self.ident}")

    def thaw(self) -> None:
        self.calls.append(f"thaw {self.ident}")

    def cuttable(self) -> bool:
        return self.has_net

    def plug(self, up: bool) -> None:
        self.calls.append(f"plug {self.ident} {up}")


@dataclass
class Rig:
    faults: list[Fault]
    respawn_delay: dict[str, float] = field(default_factory=dict)
    calls: list[str] = field(default_factory=list)
    respawns: dict[str, float] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)
    network: Network | None = None

    def __post_init__(self) -> None:
        self.procs = {i: FakeProc(i, self.calls) for i in ("uav1", "uav2", "uav3")}
        self.inj = Injector.of(
            self.faults,
            procs=self.procs,
            announce=lambda notice: self.calls.append(f"event {describe(notice)}"),
            respawn_delay=self.respawn_delay,
            schedule_respawn=self.respawns.__setitem__,
            lines=self.lines,
            network=self.network,
        )


def test_a_kill_fires_at_its_sim_time_announced_first_and_respawn_is_scheduled() -> None:
    rig = Rig([Fault(kind="kill", agent="uav2", t=10.0)], respawn_delay={"uav2": 2.5})
    assert rig.inj.step(9.9, 100.0) == []
    assert rig.calls == []
    assert rig.inj.step(10.0, 101.0) == ["kill uav2"]
    assert rig.calls == ["event kill uav2 0", "kill uav2"]
    assert rig.procs["uav2"].expected_exit
    assert rig.respawns == {"uav2": 103.5}
    assert rig.inj.log == [{"kind": "kill", "agent": "uav2", "t": 10.0, "duration": 0.0}]
    assert rig.lines == ["t=   10.0  launcher injects kill uav2"]
    # A kill fires once and never heals.
    assert rig.inj.step(50.0, 500.0) == []
    assert rig.inj.frozen == set()


def test_a_kill_without_respawn_schedules_nothing() -> None:
    rig = Rig([Fault(kind="kill", agent="uav1", t=0.0)])
    rig.inj.step(0.0, 1.0)
    assert rig.respawns == {}


def test_a_freeze_heals_after_its_wall_duration() -> None:
    rig = Rig([Fault(kind="freeze", agent="uav1", t=5.0, duration=3.0)])
    assert rig.inj.step(5.0, 100.0) == ["freeze uav1"]
    assert rig.inj.frozen == {"uav1"}
    assert rig.inj.step(60.0, 102.9) == []
    assert rig.inj.step(60.0, 103.0) == ["resume uav1"]
    assert rig.calls == [
        "event freeze uav1 3",
        "freeze uav1",
        "event resume uav1 freeze",
        "thaw uav1",
    ]
    assert rig.inj.frozen == set()
    assert rig.lines == [
        "t=    5.0  launcher injects freeze uav1 for 3s",
        "t=   60.0  launcher resumes uav1",
    ]
    assert rig.inj.pending[0].fired_wall == 100.0 and rig.inj.pending[0].healed_wall == 103.0
    assert rig.inj.step(70.0, 200.0) == []


def test_a_cut_unplugs_and_plugs_back() -> None:
    rig = Rig([Fault(kind="cut", agent="uav3", t=1.0, duration=2.0)])
    rig.inj.step(1.0, 10.0)
    assert rig.inj.frozen == {"uav3"}
    rig.inj.step(2.0, 12.0)
    assert rig.calls == [
        "event cut uav3 2",
        "plug uav3 False",
        "event resume uav3 cut",
        "plug uav3 True",
    ]
    assert rig.inj.frozen == set()


def test_a_cut_of_an_agent_without_namespace_is_logged_but_changes_nothing() -> None:
    rig = Rig([Fault(kind="cut", agent="uav3", t=1.0, duration=2.0)])
    rig.procs["uav3"].has_net = False
    assert rig.inj.step(1.0, 10.0) == ["cut uav3"]
    assert rig.calls == ["event cut uav3 2"]
    assert rig.inj.frozen == set()


def test_faults_fire_in_sim_time_order_and_skip_agents_not_started_or_unknown() -> None:
    rig = Rig(
        [
            Fault(kind="kill", agent="uav3", t=4.0),
            Fault(kind="freeze", agent="uav1", t=2.0, duration=1.0),
            Fault(kind="kill", agent="obs9", t=1.0),
            Fault(kind="kill", agent="uav2", t=1.0),
        ]
    )
    rig.procs["uav2"].is_started = False
    assert [pf.fault.agent for pf in rig.inj.pending] == ["obs9", "uav2", "uav1", "uav3"]
    assert rig.inj.step(5.0, 1.0) == ["freeze uav1", "kill uav3"]
    assert rig.inj.pending[0].fired_wall is None and rig.inj.pending[1].fired_wall is None


@dataclass
class FakeNetwork:
    calls: list[str]

    def split(self, sides: list[list[str]]) -> None:
        self.calls.append(f"split {sides}")

    def heal(self) -> None:
        self.calls.append("heal")


def split_rig(*faults: Fault) -> Rig:
    calls: list[str] = []
    return Rig(list(faults), calls=calls, network=FakeNetwork(calls))


SPLIT = Fault(kind="split", t=8.0, duration=5.0, sides=[["north"], ["south", "west"]])


def test_a_split_fires_at_its_sim_time_and_heals_after_its_wall_duration() -> None:
    rig = split_rig(SPLIT)
    assert rig.inj.sides is None
    assert rig.inj.step(7.9, 100.0) == []
    assert rig.calls == [] and rig.inj.sides is None
    assert rig.inj.step(8.0, 100.5) == ["split north|south,west"]
    # Announced before the network is cut.
    assert rig.calls == ["event split north|south,west 5", "split [['north'], ['south', 'west']]"]
    assert rig.inj.sides == [["north"], ["south", "west"]]
    assert rig.inj.log == [
        {"kind": "split", "sides": [["north"], ["south", "west"]], "t": 8.0, "duration": 5.0}
    ]
    assert rig.lines == ["t=    8.0  launcher splits the sites north|south,west for 5s"]
    assert rig.inj.pending[0].fired_wall == 100.5
    # Wall seconds, not sim seconds: sim time racing ahead does not heal it.
    assert rig.inj.step(500.0, 105.4) == []
    assert rig.inj.sides is not None
    assert rig.inj.step(501.0, 105.5) == ["heal split"]
    assert rig.calls[2:] == ["event heal split", "heal"]
    assert rig.inj.sides is None
    assert rig.inj.pending[0].healed_wall == 105.5
    assert rig.lines[1:] == ["t=  501.0  launcher heals the split"]
    # Once each.
    assert rig.inj.step(900.0, 999.0) == []
    assert len(rig.calls) == 4 and len(rig.inj.log) == 1
    # Nothing else was touched.
    assert rig.inj.frozen == set()


def test_a_split_from_the_command_line_fires_its_sides_as_resolved() -> None:
    f = parse("split", "8+5")
    assert (f.kind, f.t, f.duration, f.agent, f.sides) == ("split", 8.0, 5.0, None, [])
    resolved = Fault(kind="split", t=f.t, duration=f.duration, sides=[["site1"], ["site2"]])
    rig = split_rig(resolved)
    assert rig.inj.step(8.0, 0.0) == ["split site1|site2"]
    assert rig.calls[1] == "split [['site1'], ['site2']]"


def test_the_injectors_sides_are_its_own_copy() -> None:
    rig = split_rig(SPLIT)
    rig.inj.step(8.0, 0.0)
    assert rig.inj.sides is not None
    rig.inj.sides[0].append("x")
    assert SPLIT.sides == [["north"], ["south", "west"]]


def test_a_split_and_agent_faults_fire_in_sim_time_order() -> None:
    rig = split_rig(
        Fault(kind="freeze", agent="uav1", t=9.0, duration=1.0),
        SPLIT,
        Fault(kind="kill", agent="uav2", t=7.0),
    )
    assert rig.inj.step(10.0, 50.0) == ["kill uav2", "split north|south,west", "freeze uav1"]
    assert rig.inj.step(10.0, 51.0) == ["resume uav1"]
    assert rig.inj.step(10.0, 55.0) == ["heal split"]
    assert [row["kind"] for row in rig.inj.log] == ["kill", "split", "freeze"]


def test_two_splits_one_after_the_other() -> None:
    later = Fault(kind="split", t=20.0, duration=1.0, sides=[["north", "south"], ["west"]])
    rig = split_rig(later, SPLIT)
    assert rig.inj.step(8.0, 0.0) == ["split north|south,west"]
    assert rig.inj.step(9.0, 5.0) == ["heal split"]
    assert rig.inj.step(20.0, 6.0) == ["split north,south|west"]
    assert rig.inj.sides == [["north", "south"], ["west"]]
    assert rig.inj.step(21.0, 7.0) == ["heal split"]
    assert rig.inj.sides is None


def test_a_split_is_skipped_when_there_is_no_network() -> None:
    rig = Rig([SPLIT, Fault(kind="kill", agent="uav3", t=9.0)])
    assert rig.inj.network is None
    assert rig.inj.step(10.0, 100.0) == ["kill uav3"]
    assert rig.inj.step(30.0, 200.0) == []
    assert rig.calls == ["event kill uav3 0", "kill uav3"]
    assert rig.inj.sides is None
    assert [row["kind"] for row in rig.inj.log] == ["kill"]
    assert rig.inj.pending[0].fault.kind == "split" and rig.inj.pending[0].fired_wall is None
