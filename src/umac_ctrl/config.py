"""The service configuration: YAML in, validated frozen dataclasses out.

``load_config(path)`` returns a ``Config`` whose attribute path is the YAML key path
(``cfg.controller.iftstsmc.k1``, ``cfg.machine.joints[2].motor``). Each key's rule and, where
a key may be omitted, its default live once, in the field declarations below (the
``controller.<law>`` sections are generated from each law's ``PARAMS``); the YAML files'
comments repeat them. Every problem in a file is reported in one ``ConfigError``, one line
each: ``FILE: dotted.key: expected …, got …``.

Required sections: all eight for an emulator config; for ``transport.target: umac`` the
``plant`` section (emulator only) may be left out.
"""

# RUF009 assumes a call in a field default builds a shared default value; key() returns a
# dataclasses.Field (the rule and raw default live in its metadata), so it does not apply.
# ruff: noqa: RUF009

from __future__ import annotations

import dataclasses
import importlib.resources
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml

from umac_ctrl.control import CONTROLLERS as _LAWS
from umac_ctrl.control.gains import RULES, Param
from umac_ctrl.errors import ConfigError, UsageError
from umac_ctrl.logs.live_address import DEFAULT_PORT as DEFAULT_LIVE_PORT
from umac_ctrl.logs.live_address import EXPECTED as LIVE_EXPECTED
from umac_ctrl.logs.live_address import LiveAddress, parse_live
from umac_ctrl.pmac.errors import TransportUrlError
from umac_ctrl.pmac.urls import URL_FORMS, Endpoint, parse_url
from umac_ctrl.runtime.affinity import AUTO
from umac_ctrl.validation import (
    BAD,
    Checker,
    Context,
    Invalid,
    Reported,
    choice,
    either,
    fail,
    flag,
    identifier,
    integer,
    interval,
    join,
    key,
    list_of,
    non_negative,
    number,
    optional,
    per_joint,
    per_side,
    positive,
    rows,
    section,
    show,
    text,
    yaml_fields,
)

CONTROLLERS = tuple(_LAWS)
#: The shortest watchdog timeout allowed, in loop periods (see _check_document).
WATCHDOG_PERIODS = 3
#: The joint kinds the electro-coating cycle drives, per side (docs/PLANT.md "Joint order").
CYCLE_SIDE = ("slider", "slider", "wheel")

_finite = number()


# =========================================================================== machine


@dataclass(frozen=True)
class JointConfig:
    """One active joint, in PMAC motor order."""

    name: str = key(identifier)
    kind: str = key(choice("slider", "wheel"))
    motor: int = key(integer(1, 32, why="a Turbo PMAC motor number"))
    counts_per_unit: float = key(positive())
    output_scale: float = key(positive())
    limits: tuple[float, float] = key(interval(_finite))
    max_velocity: float = key(positive())


@dataclass(frozen=True)
class GeometryConfig:
    """Nominal mechanism dimensions (docs/PLANT.md "Parameters")."""

    link1: float = key(positive())
    link2: float = key(positive())
    slider_spacing: float = key(positive())
    wheel_ratio: float = key(positive())
    lead: float = key(positive())
    reducer: float = key(positive())


@dataclass(frozen=True)
class MassesConfig:
    """Nominal masses and inertias (docs/PLANT.md "Parameters")."""

    slider: float = key(positive())
    reflected: float = key(non_negative())
    link1: float = key(non_negative())
    link2: float = key(non_negative())
    carrier: float = key(non_negative())
    load: float = key(non_negative())
    load_com: float = key(non_negative())
    load_inertia: float = key(non_negative())
    wheel_inertia: float = key(positive())
    gravity: float = key(non_negative())


def _joints(value: Any, path: str, ctx: Context) -> tuple[JointConfig, ...]:
    joints = ctx.check(list_of(section(JointConfig), max_len=32), value, path)
    # Uniqueness is checked on the raw entries, so a duplicate is reported even when another
    # key of the same joint is wrong.
    duplicates = False
    for attr in ("motor", "name"):
        seen: dict[Any, int] = {}
        for i, item in enumerate(value if isinstance(value, list) else []):
            item_value = item.get(attr) if isinstance(item, dict) else None
            if isinstance(item_value, bool) or not isinstance(item_value, int | str):
                continue
            if item_value in seen:
                duplicates = True
                ctx.add(f"{path}[{i}].{attr}", f"expected a unique {attr}, got "
                        f"{show(item_value)} (already used by {path}[{seen[item_value]}])")
            else:
                seen[item_value] = i
    if joints is BAD or duplicates:
        raise Reported
    return joints


_joints.expected = "a list of 1 to 32 joints"


@dataclass(frozen=True)
class MachineConfig:
    """The machine: joints in motor order and the nominal mechanism."""

    joints: tuple[JointConfig, ...] = key(_joints)
    geometry: GeometryConfig = key(section(GeometryConfig))
    masses: MassesConfig = key(section(MassesConfig))


# =========================================================================== controller
# Each law's PARAMS (control/gains.py) is the only declaration of its gains: the sections here
# are generated from it, so that a law added to the registry has its section with no edit here.


class _GainSet:
    """Base of the generated gain sections: frozen dataclasses, every key optional (null = the
    law's default). They are not module attributes, so they pickle by law name."""

    law: ClassVar[str]

    def __reduce__(self) -> tuple[Any, ...]:
        return _gain_set, (self.law, {f.name: getattr(self, f.name) for f in yaml_fields(self)})


def _gain_set(law: str, values: dict[str, Any]) -> _GainSet:
    return GAINS[law](**values)


_VALUE_TYPES = {
    "vector": float | tuple[float, ...] | None,
    "choice": str | None,
    "flag": bool | None,
    "matrix": tuple[tuple[float, ...], ...] | None,
}


def _gain_check(name: str, spec: Param) -> Checker:
    """The YAML check of one parameter: a vector is a scalar or per-joint list (kept a scalar:
    make_controller broadcasts it) under its rule; a matrix's shape is checked by
    _check_matrices once every key is valid."""
    if spec.kind == "vector":
        rule = RULES[spec.rule]
        return per_joint(number(rule.lo, rule.hi, lo_open=rule.lo_open, hi_open=rule.hi_open,
                                why=rule.why.format(name=name)), expand=False)
    if spec.kind == "choice":
        return choice(*spec.rule)
    if spec.kind == "flag":
        return flag
    return rows(_finite)


def _check_matrices(gains: _GainSet, path: str, ctx: Context) -> None:
    """Each matrix parameter's shape check (its Param.check), in PARAMS order; a later matrix
    may be sized by an earlier one (given or default), so checking stops at the first misfit."""
    sizes: dict[str, int] = {}
    for name, spec in _LAWS[gains.law].PARAMS.items():
        if spec.kind != "matrix":
            continue
        given = getattr(gains, name)
        if given is not None:
            problems = spec.check([list(row) for row in given], ctx.n_joints, sizes)
            for p in problems:
                ctx.add(join(path, name) + p.where, f"expected {p.expected}, got {show(p.got)}")
            if problems:
                return
        value = spec.default if given is None else given
        if value is not None:
            sizes[name] = len(value)


def _gain_section(law: str) -> type[_GainSet]:
    cls = _LAWS[law]
    fields = [(name, _VALUE_TYPES[spec.kind], key(optional(_gain_check(name, spec)), default=None))
              for name, spec in cls.PARAMS.items()]
    doc = f"The {law} gains of {cls.__module__}.PARAMS (docs/CONTROL.md); null = the law's default."
    return dataclasses.make_dataclass(f"{cls.__name__}Gains", fields, bases=(_GainSet,),
                                      frozen=True, namespace={"law": law, "__doc__": doc,
                                                              "__module__": __name__})


#: law name -> its config section (cfg.controller.<law>), generated from the law's PARAMS.
GAINS: dict[str, type[_GainSet]] = {law: _gain_section(law) for law in CONTROLLERS}

ControllerConfig = dataclasses.make_dataclass(
    "ControllerConfig",
    [("name", str, key(choice(*CONTROLLERS))),
     *((law, section_cls, key(section(section_cls, post=_check_matrices), default={}))
       for law, section_cls in GAINS.items())],
    frozen=True,
    namespace={"__module__": __name__, "__doc__": "Which law runs, and the gain set of every law "
               "(make_controller keyword arguments)."},
)


# =========================================================================== trajectory


def _csv_path(value: Any, path: str, ctx: Context) -> Path:
    text(value, path, ctx)
    # Relative to the config file, so a config and its trajectory travel together.
    resolved = Path(value) if Path(value).is_absolute() else ctx.base_dir / value
    if not resolved.is_file():
        raise Invalid(f"expected an existing CSV file, got {show(value)} ({resolved} not found)")
    return resolved


_csv_path.expected = "a CSV file path (relative to the config file)"


@dataclass(frozen=True)
class TrajectoryConfig:
    """The reference trajectory and the metric windows (docs/CONTROL.md "Metrics")."""

    kind: str = key(choice("electrocoating", "csv"))
    csv_path: Path | None = key(optional(_csv_path), default=None)
    initial_error: tuple[float, ...] = key(per_joint(_finite, expand=True), default=0.0)
    t_ss: float = key(non_negative(), default=3.0)
    tank_window: tuple[float, float] = key(interval(non_negative(), "[start, end]"),
                                           default=[3.8, 6.0])
    convergence_threshold: tuple[float, ...] = key(per_joint(positive(), expand=True),
                                                   default=[1.0e-3, 1.0e-3, 5.0e-3])


def _check_trajectory(traj: TrajectoryConfig, path: str, ctx: Context) -> None:
    if traj.kind == "csv" and traj.csv_path is None:
        ctx.add(join(path, "csv_path"), "expected a CSV file path for kind csv, got null")


# =========================================================================== loop


@dataclass(frozen=True)
class RealtimeConfig:
    """Operating-system measures for the loop thread (each is best effort, warned if refused)."""

    sched_fifo: bool = key(flag, default=False)
    priority: int = key(integer(1, 99, why="SCHED_FIFO priority"), default=80)
    # The loop's CPU; the log writer is kept off it, a dry-run's emulator put on it.
    cpu: int | str | None = key(optional(either(
        choice(AUTO), integer(0, 1023), expected=f"{AUTO}, null or an integer in 0..1023")),
        default=AUTO)
    mlockall: bool = key(flag, default=False)
    gc_freeze: bool = key(flag, default=True)
    timer_slack_ns: int | None = key(optional(integer(1)), default=1)
    slice_us: int | None = key(optional(integer(100, 100000, why="the kernel's bounds")),
                               default=100)
    # PM QoS request held while the loop runs: 0 keeps idle CPUs polling, not halting.
    cpu_latency_us: int | None = key(optional(integer(0, 2_000_000_000)), default=0)


@dataclass(frozen=True)
class LoopConfig:
    """The fixed-rate control loop."""

    rate_hz: float = key(number(0, 10000, lo_open=True), default=1000.0)
    spin_us: int = key(integer(0), default=200)
    realtime: RealtimeConfig = key(section(RealtimeConfig), default={})


def _check_loop(loop: LoopConfig, path: str, ctx: Context) -> None:
    period_us = 1e6 / loop.rate_hz
    if loop.spin_us >= period_us:
        ctx.add(join(path, "spin_us"),
                f"expected less than the loop period ({period_us:g} us), got {loop.spin_us}")


# =========================================================================== transport


def parse_transport_url(url: str) -> Endpoint:
    """Parse a transport URL with the client's own parser; raises ``Invalid`` (a UsageError)."""
    try:
        return parse_url(url)
    except TransportUrlError as exc:
        fail(exc.expected, url)


def _url(value: Any, path: str, ctx: Context) -> str:
    parse_transport_url(value)
    return value


_url.expected = URL_FORMS


@dataclass(frozen=True)
class TransportConfig:
    """How the host reaches the PMAC (or the emulator)."""

    url: str = key(_url)
    target: str = key(choice("emulator", "umac"))
    timeout_ms: float = key(positive(), default=20.0)
    retries: int = key(integer(0, 10), default=1)

    @property
    def endpoint(self) -> Endpoint:
        """The parsed URL."""
        return parse_transport_url(self.url)


def _check_transport(transport: TransportConfig, path: str, ctx: Context) -> None:
    if transport.target != "umac":
        return
    endpoint = transport.endpoint
    if endpoint.scheme == "sim":
        ctx.add(join(path, "url"),
                f"expected a tcp, udp or serial URL for target umac, got {show(transport.url)}")
    elif endpoint.port == 0:
        ctx.add(join(path, "url"),
                f"expected a real port for target umac (0 means 'the emulator's'), "
                f"got {show(transport.url)}")


# =========================================================================== safety

_p_var = integer(0, 8191, why="a Turbo PMAC P-variable")


@dataclass(frozen=True)
class SafetyConfig:
    """Supervisor limits and the heartbeat/watchdog link."""

    following_error_limit: tuple[float, ...] = key(per_joint(positive(), expand=True))
    max_initial_error: tuple[float, ...] = key(per_joint(positive(), expand=True))
    max_comm_failures: int = key(integer(1), default=5)
    heartbeat_var: int = key(_p_var, default=1000)
    heartbeat_echo_var: int = key(_p_var, default=1001)
    heartbeat_echo_max_lag: int = key(integer(1), default=100)
    watchdog_timeout_ms: float = key(positive(), default=50.0)
    watchdog_plc: int = key(integer(1, 31, why="a background PLC number"), default=1)
    download_watchdog: bool = key(flag, default=True)


def _check_safety(safety: SafetyConfig, path: str, ctx: Context) -> None:
    if safety.heartbeat_echo_var == safety.heartbeat_var:
        ctx.add(join(path, "heartbeat_echo_var"),
                f"expected a P-variable other than heartbeat_var, got {safety.heartbeat_var}")


# =========================================================================== logging


def _dir(value: Any, path: str, ctx: Context) -> Path:
    return Path(text(value, path, ctx))


_dir.expected = "a directory path"


def _live(value: Any, path: str, ctx: Context) -> LiveAddress | None:
    if value is None or value is False:
        return None
    try:
        return parse_live(value)
    except ValueError:
        fail(_live.expected, value)


_live.expected = f"false, true (port {DEFAULT_LIVE_PORT} on loopback) or {LIVE_EXPECTED}"


@dataclass(frozen=True)
class LoggingConfig:
    """The MCAP run log."""

    enabled: bool = key(flag, default=True)
    dir: Path = key(_dir, default="runs")
    queue_size: int = key(integer(16), default=8192)
    flush_interval_s: float = key(
        number(0, 1, lo_open=True, why="a crash may lose at most one second"), default=0.5)
    chunk_size: int = key(integer(1024), default=1048576)
    # Serve the logged channels live over the Foxglove WebSocket protocol (None: off).
    live: LiveAddress | None = key(_live, default=False)


# =========================================================================== plant


@dataclass(frozen=True)
class CouplingConfig:
    """Left/right connecting-rod spring-dampers."""

    k_lin: float = key(non_negative())
    c_lin: float = key(non_negative())
    k_rot: float = key(non_negative())
    c_rot: float = key(non_negative())


@dataclass(frozen=True)
class FrictionConfig:
    """Viscous + smooth Coulomb friction per joint kind."""

    slider_viscous: float = key(non_negative())
    slider_coulomb: float = key(non_negative())
    slider_vs: float = key(positive())
    wheel_viscous: float = key(non_negative())
    wheel_coulomb: float = key(non_negative())
    wheel_vs: float = key(positive())


@dataclass(frozen=True)
class DisturbanceConfig:
    """External disturbances; slider_amp[i] acts at slider_freq[i]."""

    slider_amp: tuple[float, ...] = key(list_of(non_negative()))
    slider_freq: tuple[float, ...] = key(list_of(non_negative()))
    slider2_phase: float = key(_finite)
    wheel_amp: float = key(non_negative())
    wheel_freq: float = key(non_negative())
    noise_std: float = key(non_negative(), default=0.0)
    noise_bandwidth_hz: float = key(positive(), default=5.0)


def _check_disturbance(dist: DisturbanceConfig, path: str, ctx: Context) -> None:
    if len(dist.slider_freq) != len(dist.slider_amp):
        ctx.add(join(path, "slider_freq"),
                f"expected {len(dist.slider_amp)} frequencies (one per slider_amp), "
                f"got {len(dist.slider_freq)}")


@dataclass(frozen=True)
class BathConfig:
    """The electro-coating bath forces."""

    surface_z: float = key(_finite)
    width: float = key(positive())
    buoyancy: float = key(non_negative())
    density: float = key(non_negative())
    drag_area: float = key(non_negative())
    slam: float = key(non_negative())
    slam_tau: float = key(positive())
    rot_drag_quad: float = key(non_negative())
    rot_drag_lin: float = key(non_negative())


_rel = number(-1, lo_open=True, why="a relative error; the true value must stay positive")


@dataclass(frozen=True)
class ModelErrorConfig:
    """Relative errors of the true plant against the nominal machine."""

    load: float = key(_rel)
    link1: float = key(_rel)
    link2: float = key(_rel)
    inertia: float = key(_rel)


@dataclass(frozen=True)
class DrivesConfig:
    """Amplifier model."""

    screw_efficiency: float = key(number(0, 1, lo_open=True))
    dac_bits: int = key(integer(2, 32, why="a signed DAC needs a sign bit"))


@dataclass(frozen=True)
class EncodersConfig:
    """Encoder model."""

    bits: int = key(integer(1, 32))


_side_scale = per_side(positive())


@dataclass(frozen=True)
class AsymmetryConfig:
    """What makes the two sides differ; every default keeps the paper's symmetric plant."""

    com_offset: float = key(_finite, default=0.0)  # m, towards the left side (+)
    rod_length: float = key(positive(), default=2.0)  # m between the two P points
    friction_scale: tuple[float, float] = key(_side_scale, default=1.0)
    drive_gain: tuple[float, float] = key(_side_scale, default=1.0)
    disturbance_phase: tuple[float, float] = key(per_side(_finite), default=0.0)  # rad
    noise_streams: str = key(choice("shared", "per_side"), default="shared")


def _check_asymmetry(asym: AsymmetryConfig, path: str, ctx: Context) -> None:
    # The lever rule gives the left side 1 + 2·offset/rod_length of its half car body.
    if not abs(asym.com_offset) < 0.5 * asym.rod_length:
        ctx.add(join(path, "com_offset"),
                f"expected |com_offset| < rod_length / 2 ({0.5 * asym.rod_length:g}, so that "
                f"each side carries part of the car body), got {asym.com_offset:g}")


@dataclass(frozen=True)
class PlantConfig:
    """The emulated reference plant (docs/PLANT.md "Uncertainties"); emulator and simulate only."""

    seed: int = key(integer(0))
    uncertainty_scale: float = key(non_negative())
    coupling: CouplingConfig = key(section(CouplingConfig))
    friction: FrictionConfig = key(section(FrictionConfig))
    disturbance: DisturbanceConfig = key(section(DisturbanceConfig, post=_check_disturbance))
    bath: BathConfig = key(section(BathConfig))
    model_error: ModelErrorConfig = key(section(ModelErrorConfig))
    drives: DrivesConfig = key(section(DrivesConfig))
    encoders: EncodersConfig = key(section(EncodersConfig))
    servo_hz: float = key(number(100, 20000))
    command_latency_us: float = key(non_negative(), default=0.0)
    command_jitter_us: float = key(non_negative(), default=0.0)
    asymmetry: AsymmetryConfig = key(section(AsymmetryConfig, post=_check_asymmetry), default={})


# =========================================================================== the document


@dataclass(frozen=True)
class Config:
    """A validated configuration; attribute paths are the YAML key paths."""

    machine: MachineConfig = key(section(MachineConfig))
    controller: ControllerConfig = key(section(ControllerConfig))
    trajectory: TrajectoryConfig = key(section(TrajectoryConfig, post=_check_trajectory))
    loop: LoopConfig = key(section(LoopConfig, post=_check_loop))
    transport: TransportConfig = key(section(TransportConfig, post=_check_transport))
    safety: SafetyConfig = key(section(SafetyConfig, post=_check_safety))
    logging: LoggingConfig = key(section(LoggingConfig))
    plant: PlantConfig | None = key(optional(section(PlantConfig)), default=None)
    source: Path = dataclasses.field(default=Path(), compare=False)
    text: str = dataclasses.field(default="", repr=False, compare=False)

    @property
    def n_joints(self) -> int:
        """Number of active joints."""
        return len(self.machine.joints)


def _check_document(cfg: Config, path: str, ctx: Context) -> None:
    if cfg.plant is None and cfg.transport.target == "emulator":
        ctx.add("plant", f"missing required key for target emulator, expected {_PLANT_EXPECTED}")
    kinds = tuple(j.kind for j in cfg.machine.joints)
    if cfg.trajectory.kind == "electrocoating" and kinds != CYCLE_SIDE * 2:
        ctx.add("trajectory.kind", "expected csv unless machine.joints are "
                f"{'/'.join(CYCLE_SIDE * 2)} (the electro-coating cycle's), got electrocoating")
    # The watchdog PLC kills the motors when the heartbeat is older than its timeout: a timeout
    # of fewer than WATCHDOG_PERIODS loop periods trips on the first late cycle (or on every
    # cycle, at a serial link's rates), and the run aborts with motors_killed.
    shortest_ms = WATCHDOG_PERIODS * 1e3 / cfg.loop.rate_hz
    if cfg.safety.download_watchdog and cfg.safety.watchdog_timeout_ms < shortest_ms:
        ctx.add("safety.watchdog_timeout_ms",
                f"expected at least {WATCHDOG_PERIODS} loop periods "
                f"({shortest_ms:g} ms at loop.rate_hz {cfg.loop.rate_hz:g}), "
                f"got {cfg.safety.watchdog_timeout_ms:g}")
    limits = cfg.safety.max_initial_error
    for i, (e0, limit) in enumerate(zip(cfg.trajectory.initial_error, limits, strict=True)):
        if abs(e0) > limit:
            ctx.add(f"trajectory.initial_error[{i}]",
                    f"expected |e0| <= safety.max_initial_error ({limit:g}), got {e0:g}")


_PLANT_EXPECTED = section(PlantConfig).expected
_document = section(Config, post=_check_document)


# =========================================================================== YAML


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (plain YAML only: no object construction) that also rejects duplicate
    keys, which SafeLoader silently resolves to the last one, and reads ``1e-4`` as a float as
    YAML 1.2 does (YAML 1.1 needs ``1.0e-4``, and a gain silently becoming a string is a trap).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        first: dict[tuple[str, str], int] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue
            ident = (key_node.tag, key_node.value)
            if ident in first:
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"duplicate key {key_node.value!r} (first at line {first[ident] + 1})",
                    key_node.start_mark)
            first[ident] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)

_TAG = re.compile(r"tag '([^']*)'")
#: Used when machine.joints is unusable, so per-joint lists can still be checked.
_FALLBACK_JOINTS = 6


def _yaml_problem(exc: yaml.MarkedYAMLError) -> str:
    problem = " ".join(str(exc.problem or exc.context or "").split())
    tag = _TAG.search(problem) if isinstance(exc, yaml.constructor.ConstructorError) else None
    if tag:
        shown = tag.group(1).replace("tag:yaml.org,2002:", "!!")
        return f"expected plain YAML, got tag {shown} (tags that construct objects are refused)"
    if isinstance(exc, yaml.constructor.ConstructorError):
        return problem
    mark = exc.problem_mark or exc.context_mark
    context = " ".join(str(exc.context).split()) if exc.context and exc.problem else ""
    where = f" (column {mark.column + 1})" if mark else ""
    return f"invalid YAML: {context + ', ' if context else ''}{problem}{where}"


def _parse(text: str, source: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}: " if mark else ""
        raise ConfigError([f"{source}: {where}{_yaml_problem(exc)}"]) from None
    except yaml.reader.ReaderError as exc:
        raise ConfigError([f"{source}: position {exc.position}: expected printable text, got "
                           f"character #x{exc.character:04x}"]) from None
    except yaml.YAMLError as exc:
        raise ConfigError([f"{source}: invalid YAML: {' '.join(str(exc).split())}"]) from None
    except RecursionError:
        raise ConfigError([f"{source}: expected a YAML document, got one nested too deeply"]) \
            from None


def _peek_n_joints(data: Any) -> int:
    machine = data.get("machine") if isinstance(data, dict) else None
    joints = machine.get("joints") if isinstance(machine, dict) else None
    return len(joints) if isinstance(joints, list) and joints else _FALLBACK_JOINTS


# =========================================================================== public API


def config_from_text(text: str, source: str, base_dir: Path | None = None) -> Config:
    """Validate YAML ``text``; ``source`` names it in problems (and becomes ``cfg.source``).

    Relative paths inside (trajectory.csv_path) resolve against ``base_dir``, by default the
    directory of ``source``. Raises ``ConfigError`` listing every problem.
    """
    data = _parse(text, source)
    if data is None:
        raise ConfigError([f"{source}: expected a mapping of sections "
                           f"({', '.join(f.name for f in yaml_fields(Config))}), "
                           "got an empty document"])
    base = Path(source).parent if base_dir is None else base_dir
    ctx = Context(source, _peek_n_joints(data), base)
    cfg = ctx.check(_document, data, "")
    if cfg is BAD:
        raise ConfigError(ctx.problems)
    return dataclasses.replace(cfg, source=Path(source), text=text)


def load_config(path: str | Path) -> Config:
    """Read and validate the config file ``path``; raises ``ConfigError`` listing every problem."""
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError([f"{source}: expected a config file, got no such file"]) from None
    except IsADirectoryError:
        raise ConfigError([f"{source}: expected a config file, got a directory"]) from None
    except PermissionError:
        raise ConfigError([f"{source}: expected a readable file, got permission denied"]) \
            from None
    except OSError as exc:
        raise ConfigError([f"{source}: expected a readable file, got {exc.strerror}"]) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError([f"{source}: expected UTF-8 text, got an undecodable byte at "
                           f"offset {exc.start}"]) from None
    return config_from_text(text, source)


def default_config_path() -> Path:
    """The emulator config installed with the package (the ``dry-run`` default)."""
    return Path(str(importlib.resources.files("umac_ctrl") / "data" / "emulator.yaml"))


def controller_kwargs(cfg: Config, name: str | None = None) -> dict[str, Any]:
    """The ``make_controller`` keyword arguments of controller ``name`` (default: the configured).

    Per-joint lists become numpy arrays, nulls are dropped (the law's default applies), and
    for iftstsmc the RBF input scaling defaults come from machine.joints: q_center = middle of
    the limits, q_span = half their range, v_span = max_velocity.
    """
    name = cfg.controller.name if name is None else name
    if name not in CONTROLLERS:
        raise UsageError(f"unknown controller {name!r}, expected one of {', '.join(CONTROLLERS)}")
    gains = getattr(cfg.controller, name)
    kwargs: dict[str, Any] = {}
    for f in yaml_fields(type(gains)):
        value = getattr(gains, f.name)
        if value is not None:
            kwargs[f.name] = np.array(value, dtype=float) if isinstance(value, tuple) else value
    if name == "iftstsmc":
        lo = np.array([j.limits[0] for j in cfg.machine.joints])
        hi = np.array([j.limits[1] for j in cfg.machine.joints])
        kwargs.setdefault("q_center", (lo + hi) / 2)
        kwargs.setdefault("q_span", (hi - lo) / 2)
        kwargs.setdefault("v_span", np.array([j.max_velocity for j in cfg.machine.joints]))
    return kwargs


_PATH_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[0-9]+\])*)")
_OVERRIDE_HEADER = "# override: "


def _plain(value: Any) -> Any:
    """``value`` as plain YAML data (numpy scalars and arrays, tuples and paths converted)."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def _assign(data: dict, dotted: str, value: Any, source: str) -> None:
    parts = dotted.split(".")
    if not all(_PATH_PART.fullmatch(p) for p in parts):
        raise ConfigError([f"{source}: expected a key path like plant.uncertainty_scale or "
                           f"machine.joints[2].motor, got {show(dotted)}"])
    steps: list[str | int] = []
    for part in parts:
        name, indices = _PATH_PART.fullmatch(part).groups()
        steps.append(name)
        steps.extend(int(i) for i in re.findall(r"[0-9]+", indices))
    node: Any = data
    where = ""
    for step, nxt in itertools.pairwise(steps):
        node = _descend(node, step, isinstance(nxt, int), where, source)
        where = f"{where}[{step}]" if isinstance(step, int) else join(where, step)
    _descend(node, steps[-1], False, where, source)  # checks the container
    node[steps[-1]] = value


def _descend(node: Any, step: str | int, want_list: bool, where: str, source: str) -> Any:
    """The child ``step`` of ``node``, creating a missing mapping key on the way."""
    label = where or "the document"
    if isinstance(step, int):
        if not isinstance(node, list) or step >= len(node):
            size = f"a list of {len(node)}" if isinstance(node, list) else show(node)
            raise ConfigError([f"{source}: {where}: expected a list with an item [{step}], "
                               f"got {size}"])
        return node[step]
    if not isinstance(node, dict):
        raise ConfigError([f"{source}: {label}: expected a mapping, got {show(node)}"])
    if step not in node or node[step] is None:
        node[step] = [] if want_list else {}
    return node[step]


def override(cfg: Config, dotted: str, value: Any) -> Config:
    """A copy of ``cfg`` with the key at ``dotted`` set to ``value``, validated like the file.

    ``cfg.text`` of the result is the effective YAML (so log metadata records what ran), headed
    by one ``# override:`` comment per override applied.
    """
    source = str(cfg.source)
    data = yaml.load(cfg.text, Loader=_Loader)  # valid YAML: it was loaded once
    _assign(data, dotted, _plain(value), source)
    header = [ln for ln in cfg.text.splitlines(keepends=True) if ln.startswith(_OVERRIDE_HEADER)]
    try:
        body = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    except yaml.representer.RepresenterError:
        raise ConfigError([f"{source}: {dotted}: expected a YAML value, got "
                           f"{type(value).__name__}"]) from None
    line = f"{_OVERRIDE_HEADER}{dotted} = {' '.join(repr(value).split())}\n"
    return config_from_text("".join(header) + line + body, source)
