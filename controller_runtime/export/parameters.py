"""The controller FMU's variables for one scenario: the plant's state as inputs, the commands,
surfaces and reference point as outputs, and every gain, nominal-model value and reference
parameter the scenario's law, allocation and reference read (native/sliding_mode.c), under the
scenario's own names, with its values as start values."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from controller_runtime.errors import UserError
from controller_runtime.runtime.closed_loop import ClosedLoop
from controller_runtime.runtime.native_loop import LAWS, reference_values, smc_modes, smc_values

INPUTS = (("x", "m", "World position x (east) of the plant"), ("y", "m", "World position y (north) of the plant"),
          ("theta", "rad", "Heading, counter-clockwise from the x axis"),
          ("u", "m/s", "Surge velocity (body, forward)"), ("v", "m/s", "Sway velocity (body, to the left)"),
          ("r", "rad/s", "Yaw rate, counter-clockwise"))
OUTPUTS = (("T", "N", "Thrust command (eqs. (17), (19) and the allocation)"),
           ("delta", "rad", "Rudder / thrust-vector command; positive pushes the stern left (eqs. (18), (20))"),
           ("s1", "m/s", "Sliding surface S1 of the surge velocity error, eq. (12)"),
           ("s2", "m/s", "Sliding surface S2 of the sway velocity error, eq. (12)"),
           ("x_d", "m", "Reference position x at this tick"), ("y_d", "m", "Reference position y at this tick"))
FIRST_PARAMETER = 1 + len(INPUTS) + len(OUTPUTS)  # value references: time 0, inputs, outputs, parameters
STATE = tuple(n for n, _, _ in INPUTS)  # in a loop: the plant's outputs the controller reads
COMMANDS = ("T", "delta")  # and the controller's outputs the plant takes

PYTHON_ONLY = {
    "underactuated_fxtsmc": "its feed-forward flies a virtual craft planned with CasADi over the whole reference",
    "nmpc": "it solves a nonlinear program with CasADi and IPOPT every tick",
    "pid": "it is a baseline written in Python only, with no C version",
}
# rules the C model checks (controller_model.c's RULE_ names)
ANY, POSITIVE, NON_NEGATIVE, ABOVE_ONE, HALF_TO_ONE, ZERO_TO_ONE = (
    "RULE_ANY", "RULE_POSITIVE", "RULE_NON_NEGATIVE", "RULE_ABOVE_ONE", "RULE_HALF_TO_ONE", "RULE_ZERO_TO_ONE")


@dataclass(frozen=True)
class Parameter:
    """One parameter: its FMU name, the ModelData member that holds it, its start value."""

    name: str
    member: str
    start: float
    unit: str
    rule: str
    tunable: bool
    description: str


# acv_smc field -> (FMU name, unit, rule, description), for the fields every law reads
COMMON = {
    "m": ("nominal_m", "kg", POSITIVE, "Mass of the controller's model, eqs. (17)-(18)"),
    "b_f": ("nominal_b_f", "", POSITIVE, "Thrust force scaling of the controller's model"),
    "d_u": ("nominal_d_u", "N.s/m", NON_NEGATIVE, "Viscous surge friction of the controller's model"),
    "d_v": ("nominal_d_v", "N.s/m", NON_NEGATIVE, "Viscous sway friction of the controller's model"),
    "d_us": ("nominal_d_us", "N", NON_NEGATIVE, "Coulomb surge friction of the controller's model"),
    "d_vs": ("nominal_d_vs", "N", NON_NEGATIVE, "Coulomb sway friction of the controller's model"),
    "k_x": ("k_x", "1/s", POSITIVE, "Guidance gain k_x, eq. (4)"),
    "l_x": ("l_x", "m/s", POSITIVE, "Guidance saturation l_x, eq. (4)"),
    "k_y": ("k_y", "1/s", POSITIVE, "Guidance gain k_y, eq. (5)"),
    "l_y": ("l_y", "m/s", POSITIVE, "Guidance saturation l_y, eq. (5)"),
    "k_T": ("k_T", "N", POSITIVE, "Thrust switching gain, eq. (19)"),
    "k_delta": ("k_delta", "rad", POSITIVE, "Rudder switching gain, eq. (20)"),
    "gamma": ("gamma", "", POSITIVE, "Slope of the sigmoid sgm, eq. (21)"),
    "sigma": ("sigma", "", POSITIVE, "Height of the sigmoid sgm, eq. (21)"),
    "heading_gain": ("heading_gain", "", POSITIVE, "Rudder per radian of bearing (heading allocation)"),
    "yaw_damping": ("yaw_damping", "", NON_NEGATIVE, "Rudder per rad/s of yaw rate (heading allocation)"),
    "turn_thrust": ("turn_thrust", "N", NON_NEGATIVE, "Thrust added while turning (heading allocation)"),
    "T_max": ("T_max", "N", POSITIVE, "Highest thrust command (actuator limits)"),
    "delta_max": ("delta_max", "rad", POSITIVE, "Largest rudder command (actuator limits)"),
}
LAW_TERMS = {  # law_a, law_b, law_g1, law_g2 by law; None: the law does not read it
    "LAW_FIXED_TIME": (("alpha", POSITIVE, "Gain of the |e|^(m/n) term, eqs. (12)-(13)"),
                       ("beta", POSITIVE, "Gain of the |e|^(p/q) term, eqs. (12)-(13)"),
                       ("m_over_n", ABOVE_ONE, "Exponent m/n of Table 2, eqs. (12)-(13)"),
                       ("p_over_q", HALF_TO_ONE, "Exponent p/q of Table 2, eqs. (12)-(13)")),
    "LAW_FINITE_TIME": (None, ("beta", POSITIVE, "Gain of the |e|^(p/q) term"), None,
                        ("p_over_q", ZERO_TO_ONE, "Exponent p/q")),
    "LAW_BOUNDARY_LAYER": (("lam", POSITIVE, "Surface slope: S = e + lam int(e)"),
                           ("eta", POSITIVE, "Reaching gain: dS/dt = -eta sat(S/phi)"),
                           ("phi", POSITIVE, "Boundary layer width"), None),
}
REFERENCE_TERMS = {
    "REF_PAPER": (("amplitude", "m/s", ANY), ("omega", "rad/s", POSITIVE)),
    "REF_CIRCLE": (("radius", "m", POSITIVE), ("omega", "rad/s", ANY), ("phase", "rad", ANY),
                   ("center_x", "m", ANY), ("center_y", "m", ANY)),
    "REF_FIGURE_EIGHT": (("width", "m", POSITIVE), ("height", "m", POSITIVE), ("omega", "rad/s", ANY),
                         ("center_x", "m", ANY), ("center_y", "m", ANY)),
}


def refusal(scenario: Any) -> str:
    """Why the scenario's controller cannot be an FMU ('' when it can)."""
    kind = scenario.controller_type
    if kind in PYTHON_ONLY:
        return f"controller {kind!r} exists only in Python: {PYTHON_ONLY[kind]}"
    ref = scenario.config.reference.__struct_config__.tag
    if ref not in ("paper", "circle", "figure_eight"):
        return f"reference {ref!r} has no C version (paper, circle and figure_eight have)"
    if scenario.config.excitation.active():
        return "its [excitation] adds to the commands outside the controller"
    return ""


def check_loop(scenario: Any, what: str) -> None:
    """UserError naming why the scenario's loop cannot be `what` (an SSP, a container FMU): a
    controller without C, a disturbance (the runtime drives it; no FMU of the loop has it), a
    user's plant FMU (the loop holds the built-in one)."""
    if why := refusal(scenario):
        raise UserError(f"the controller FMU: {why}")
    if scenario.disturbance.active():
        raise UserError(f"the scenario's [disturbance] drives the plant from the runtime; {what} has no component "
                        "for it (its plant inputs F_wu, F_wv, M_wr would stay 0)")
    if scenario.fmu.path:
        raise UserError(f"the scenario's plant is a user FMU ([fmu] path); {what} holds the built-in plant")


def controller_parameters(scenario: Any) -> tuple[dict[str, str | int], str, list[Parameter]]:
    """(the acv_smc modes, the reference's C name, the parameters) of the scenario's controller;
    UserError naming why when it has no C version."""
    if why := refusal(scenario):
        raise UserError(f"the controller FMU: {why}")
    loop = ClosedLoop(scenario)
    ctrl = loop.controller
    if type(ctrl) not in LAWS:  # refusal() names every controller without a C law
        raise UserError(f"the controller FMU: controller {ctrl.name} has no C version")
    modes, values = smc_modes(ctrl), smc_values(ctrl)
    out = [Parameter("period", "smc.dt", values.pop("dt"), "s", POSITIVE, False,
                     "Control period: each communication step is a whole number of them"),
           Parameter("max_thrust", "max_thrust", scenario.divergence.max_thrust, "N", POSITIVE, False,
                     "A command above this magnitude is an error: the loop diverged")]
    for field, term in zip(("law_a", "law_b", "law_g1", "law_g2"), LAW_TERMS[modes["law"]], strict=True):
        value = values.pop(field)
        if term is not None:
            out.append(Parameter(term[0], f"smc.{field}", value, "", term[1], True, term[2]))
    for field, value in values.items():
        name, unit, rule, text = COMMON[field]
        out.append(Parameter(name, f"smc.{field}", value, unit, rule, True, text))
    kind, ref_values = reference_values(loop.reference)
    for i, ((name, unit, rule), value) in enumerate(zip(REFERENCE_TERMS[kind], ref_values, strict=True)):
        out.append(Parameter(name, f"ref.p[{i}]", value, unit, rule, True, f"Reference {name}"))
    return modes, kind, out
