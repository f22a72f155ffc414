"""The choice lists and defaults have one home (camkit.options): the pipeline reader,
the domain code, the CLI help and the README agree with it."""
import re
from pathlib import Path

from camkit import options
from camkit.cli import build_parser
from camkit.io.pipeline_config import OperationSpec, OutputSpec
from camkit.motion.interpolate import END_CONDITIONS
from camkit.toolpath.frames import TOOL_SIDES
from camkit.toolpath.orientation import MODES, OrientationRules
from camkit.toolpath.plan import PassSettings

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_config_dataclasses_take_their_defaults_from_options():
    op = OperationSpec(passes=(0.0,))
    for key, value in options.OPERATION_DEFAULTS.items():
        assert getattr(op, key) == value, key
    out = OutputSpec(dir=Path("x"))
    for key, value in options.OUTPUT_DEFAULTS.items():
        assert getattr(out, key) == value, key


def test_domain_code_uses_the_same_lists_and_defaults():
    assert END_CONDITIONS == options.END_CONDITIONS
    assert TOOL_SIDES == options.TOOL_SIDES
    assert MODES == options.ORIENTATIONS
    d = options.OPERATION_DEFAULTS
    rules = OrientationRules.defaults()
    assert (rules.lead, rules.tilt, rules.max_lead, rules.max_tilt, rules.mode) == (
        d["lead"], d["tilt"], d["max_lead"], d["max_tilt"], d["orientation"])
    s = PassSettings(cc_tolerance=0.05, rules=rules)
    assert s.samples_per_segment == d["samples_per_segment"]
    assert s.max_iterations == d["max_iterations"]


def test_readme_states_the_defaults():
    d, o = options.OPERATION_DEFAULTS, options.OUTPUT_DEFAULTS
    for key, value in (("max_tilt", d["max_tilt"]), ("lead_step", d["lead_step"]),
                       ("tilt_step", d["tilt_step"]), ("samples_per_segment", d["samples_per_segment"]),
                       ("feedrate", o["feedrate"]), ("rapid_clearance", o["rapid_clearance"])):
        m = re.search(rf"`(?:output\.|operation\.)?{key}` \(([0-9.]+)", README)
        assert m, key
        assert float(m.group(1)) == value, key
    m = re.search(r"`max_iterations`\s*\(([0-9]+)\)", README, re.S)
    assert m and int(m.group(1)) == d["max_iterations"]


def test_cli_help_states_the_defaults():
    text = build_parser()._subparsers._group_actions[0].choices["verify"].format_help()
    assert f"default {options.OPERATION_DEFAULTS['gouge_tolerance']:g}" in text
    assert f"default {options.OPERATION_DEFAULTS['tolerance']:g}" in text
