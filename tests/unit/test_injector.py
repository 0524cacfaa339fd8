"""The fault injector with fake process handles: what fires when, what heals, in what order."""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.faults import Injector
from schemas.scenario import Fault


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

    def __post_init__(self) -> None:
        self.procs = {i: FakeProc(i, self.calls) for i in ("uav1", "uav2", "uav3")}
        self.inj = Injector.of(
            self.faults,
            procs=self.procs,
            announce=lambda t, detail: self.calls.append(f"event {detail}"),
            respawn_delay=self.respawn_delay,
            schedule_respawn=self.respawns.__setitem__,
            lines=self.lines,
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
    assert rig.calls == ["event freeze uav1 3", "freeze uav1", "event resume uav1", "thaw uav1"]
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
        "event resume uav3",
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
