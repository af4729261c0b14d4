"""avrpid gen: the golden header, validation errors, Ziegler-Nichols, rounding and safe writing."""

from __future__ import annotations

import re
import subprocess
import textwrap
from pathlib import Path

import pytest

from avrpid import model
from avrpid.gen import cli, config, factors, header, macros
from avrpid.targets.paths import INCLUDE, REPO

GOLDEN = Path(__file__).parent / "golden" / "pid_config.h"

VALID = """\
[pid]
sample_period = 0.01
kp = 2.0
ti = 0.05
td = 0.02
[output]
min = 0
max = 1023
"""


def write(directory: Path, text: str, name: str = "config.toml") -> Path:
    path = directory / name
    path.write_text(textwrap.dedent(text))
    return path


def derive(text: str) -> factors.Derived:
    return factors.derive(config.parse(textwrap.dedent(text), "test.toml"))


def test_example_config_gives_the_golden_header(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(REPO)
    output = tmp_path / "pid_config.h"
    assert cli.main(["gen", "firmware/config/default.toml", "-o", str(output)]) == 0
    assert output.read_bytes() == GOLDEN.read_bytes()


def test_golden_header_holds_the_hand_computed_factors() -> None:
    # default.toml: T = 0.01 s, Kp = 2, Ti = 0.05 s, Td = 0.02 s, output 0..1023.
    # AVR221's 128 is exact for P (2·128 = 256) and D (2·0.02/0.01·128 = 512). For I it is not:
    # 0.4·128 = 51.2 -> 51, only 6 bits. With the integral 8 bits finer: 0.4·2^15 = 13107.2 -> 13107
    # (14 bits, −0.0015 %). The integral limit is the output range in 2^-15 counts: 1023·2^15 = 33521664,
    # AVR221's maxSumError 33521664 // 13107 = 2557.
    text = GOLDEN.read_text()
    expected = {"PID_P_FACTOR": "256", "PID_I_FACTOR": "13107", "PID_D_FACTOR": "512",
                "PID_L0_SUM_SHIFT": "7", "PID_L0_P_SHIFT_DOWN": "0", "PID_L0_D_SHIFT_DOWN": "0",
                "PID_L0_INTEGRAL_SHIFT_DOWN": "8",
                "PID_INTEGRAL_MIN": "0L", "PID_INTEGRAL_MAX": "33521664L", "PID_OUTPUT_MIN": "0",
                "PID_OUTPUT_MAX": "1023", "PID_SAMPLE_PERIOD_US": "10000UL", "PID_MAX_SUM_ERROR": "2557L",
                "PID_L0_ANTI_WINDUP": "PID_ANTI_WINDUP_CLAMP", "PID_L0_SETPOINT_WEIGHT_P": "PID_WEIGHT_ONE",
                "PID_L0_SETPOINT_WEIGHT_D": "PID_WEIGHT_ZERO", "PID_L0_DERIVATIVE_FILTER": "0",
                "PID_L0_REVERSE_ACTING": "0",
                "PID_L0_INTEGRAL_ACTION": "1", "PID_L0_DERIVATIVE_ACTION": "1"}
    for name, value in expected.items():
        assert re.search(rf"^#define {name} +{value} +/\*", text, re.MULTILINE), name
    assert "(-0.002 %, 14 bits)" in text  # 13107 / 13107.2 − 1


def test_generation_is_deterministic_and_rewrites_only_on_change(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    source = write(tmp_path, VALID)
    (tmp_path / "out").mkdir()
    output = tmp_path / "out" / "pid_config.h"
    assert cli.main(["gen", str(source), "-o", str(output)]) == 0
    first = output.read_bytes()
    stamp = output.stat().st_mtime_ns
    assert cli.main(["gen", str(source), "-o", str(output)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"wrote {output}", f"unchanged {output}"]
    assert output.read_bytes() == first and output.stat().st_mtime_ns == stamp
    assert sorted(path.name for path in output.parent.iterdir()) == ["pid_config.h"]


ERRORS = [
    ("malformed TOML", "[pid\nkp = 1\n", "TOML syntax", "line 1, column"),
    ("unknown key", VALID.replace("kp =", "kpp = 1\nkp ="), "pid.kpp", "unknown key"),
    ("unknown table", VALID + "[outputs]\nmin = 0\n", "outputs", "unknown key"),
    ("zero period", VALID.replace("sample_period = 0.01", "sample_period = 0"), "pid.sample_period",
     "must be > 0"),
    ("negative period", VALID.replace("sample_period = 0.01", "sample_period = -1"), "pid.sample_period",
     "must be > 0"),
    ("missing period", VALID.replace("sample_period = 0.01\n", ""), "pid.sample_period", "missing"),
    ("negative ti", VALID.replace("ti = 0.05", "ti = -0.05"), "pid.ti", "must be >= 0"),
    ("negative td", VALID.replace("td = 0.02", "td = -1"), "pid.td", "must be >= 0"),
    ("negative kp", VALID.replace("kp = 2.0", "kp = -2.0"), "pid.kp", "must be >= 0"),
    ("negative ki", "[pid]\nsample_period = 0.01\nkp = 1\nki = -3\n", "pid.ki", "must be >= 0"),
    ("string gain", VALID.replace("kp = 2.0", 'kp = "2.0"'), "pid.kp", "must be a number"),
    ("boolean gain", VALID.replace("kp = 2.0", "kp = true"), "pid.kp", "must be a number"),
    # Even at scale 2^0: Kp = 40000 and Kd/T = 2·200/0.01 = 40000 exceed int16.
    ("P factor beyond int16", VALID.replace("kp = 2.0", "kp = 40000.0"), "pid.kp", "exceeds 32767"),
    ("D factor beyond int16", VALID.replace("td = 0.02", "td = 200.0"), "pid.td", "exceeds 32767"),
    # Ki·T = 2·0.01/1e13 = 2e-15: below 0.1 even at 2^45 (F = 13, a 64-bit integral 32 bits finer), so 0.
    ("I factor rounds to 0", VALID.replace("ti = 0.05", "ti = 1e13"), "pid.ti", "rounds to 0"),
    ("b above 1", VALID.replace("td = 0.02", "td = 0.02\nb = 1.5"), "pid.b", "within 0..1"),
    ("negative c", VALID.replace("td = 0.02", "td = 0.02\nc = -0.1"), "pid.c", "within 0..1"),
    ("c without derivative", VALID.replace("td = 0.02", "c = 0.5"), "pid.c", "weights a term"),
    ("zero n", VALID.replace("td = 0.02", "td = 0.02\nn = 0"), "pid.n", "must be > 0"),
    ("n without derivative", VALID.replace("td = 0.02", "n = 10"), "pid.n", "no derivative action"),
    ("n with kp = 0", VALID.replace("kp = 2.0\nti = 0.05\ntd = 0.02", "kp = 0.0\nkd = 0.04\nn = 10"), "pid.n",
     "needs kp > 0"),
    ("unknown scaling", VALID.replace("td = 0.02", 'td = 0.02\nscaling = "dynamic"'), "pid.scaling",
     'must be "fixed" or "run-time"'),
    ("unknown direction", VALID.replace("td = 0.02", 'td = 0.02\ndirection = "inverse"'), "pid.direction",
     'must be "direct" or "reverse"'),
    ("kt without integral action",
     VALID.replace("ti = 0.05\n", "") + "[anti_windup]\nmethod = \"back-calculation\"\nkt = 10\n",
     "anti_windup.kt", "needs integral action"),
    ("kt and tt", VALID + "[anti_windup]\nkt = 10\ntt = 0.1\n", "anti_windup.tt", "given twice"),
    ("tracking faster than T", VALID + "[anti_windup]\nmethod = \"back-calculation\"\ntt = 0.001\n", "anti_windup.tt",
     "below the sample period"),
    ("tracking time without a method", VALID + "[anti_windup]\ntt = 0.03\n", "anti_windup.tt",
     'add method = "back-calculation"'),
    ("kt with clamping", VALID + "[anti_windup]\nmethod = \"clamp\"\nkt = 10\n", "anti_windup.kt",
     "only back-calculation"),
    ("unknown anti-windup method", VALID + "[anti_windup]\nmethod = \"integrator-off\"\n", "anti_windup.method",
     "must be \"clamp\" or \"back-calculation\""),
    ("min equal to max", VALID.replace("max = 1023", "max = 0"), "output.min", "must be below output.max"),
    ("min above max", VALID.replace("min = 0", "min = 2000"), "output.min", "must be below output.max"),
    ("limit beyond int16", VALID.replace("max = 1023", "max = 40000"), "output.max", "must fit int16"),
    ("fractional limit", VALID.replace("max = 1023", "max = 10.5"), "output.max", "must be an integer"),
    ("unknown Ziegler-Nichols type",
     "[pid]\nsample_period = 0.01\n[pid.ziegler_nichols]\ncontroller = \"PIDF\"\nkc = 2\npc = 1\n",
     "pid.ziegler_nichols.controller", "must be one of 'P', 'PI', 'PD', 'PID'"),
    ("Ziegler-Nichols and kp",
     "[pid]\nsample_period = 0.01\nkp = 1\n[pid.ziegler_nichols]\ncontroller = \"PI\"\nkc = 2\npc = 1\n",
     "pid.ziegler_nichols", "gains given twice"),
    ("ti and ki", "[pid]\nsample_period = 0.01\nkp = 1\nti = 1\nki = 1\n", "pid.ki", "gains given twice"),
    ("td and kd", "[pid]\nsample_period = 0.01\nkp = 1\ntd = 1\nkd = 1\n", "pid.kd", "gains given twice"),
    ("missing Kc", "[pid]\nsample_period = 0.01\n[pid.ziegler_nichols]\ncontroller = \"P\"\npc = 1\n",
     "pid.ziegler_nichols.kc", "ultimate gain"),
    ("non-positive max_i_term", VALID + "max_i_term = 0\n", "output.max_i_term", "must be > 0"),
    ("max_i_term excluding the output range", VALID.replace("min = 0", "min = 100") + "max_i_term = 50\n",
     "output.max_i_term", "leaves no integral within the output range"),
    ("input min above max", VALID + "[input]\nmin = 100\nmax = 10\n", "input.min", "must be below input.max"),
    # b = 0 with Kp = 20000 over the whole int16 input: an integral of 6.6e8 counts.
    ("integral beyond int32", VALID.replace("kp = 2.0", "kp = 20000.0").replace("td = 0.02", "b = 0"),
     "input.min", "beyond the 536870912 int32 can hold"),
    ("input beyond int16", VALID + "[input]\nmax = 70000\n", "input.max", "must fit int16"),
    ("MCU that is no -mmcu name", VALID + "[target]\nmcu = \"ATmega 8\"\n", "target.mcu", "avr-gcc -mmcu name"),
    ("excessive f_cpu", VALID + "[target]\nf_cpu = 40000000\n", "target.f_cpu", "must be 1..20000000"),
    ("excessive f_cpu for an ATxmega", VALID + "[target]\nmcu = \"atxmega128a4u\"\nf_cpu = 40000000\n",
     "target.f_cpu", "must be 1..32000000"),
    ("sample period shorter than a step", VALID.replace("sample_period = 0.01", "sample_period = 1e-6"),
     "pid.sample_period", "shorter than one pid_step"),
]


@pytest.mark.parametrize(("text", "field", "fragment"), [case[1:] for case in ERRORS],
                         ids=[case[0] for case in ERRORS])
def test_bad_input_exits_2_with_one_line_and_leaves_the_output_alone(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str, fragment: str) -> None:
    source = write(tmp_path, text)
    output = tmp_path / "pid_config.h"
    output.write_text("previous header\n")
    assert cli.main(["gen", str(source), "-o", str(output)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"avrpid: error: {source}: {field}: ")
    assert fragment in lines[0]
    assert output.read_text() == "previous header\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["config.toml", "pid_config.h"]


def test_missing_config_file_is_reported_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    absent = tmp_path / "absent.toml"
    assert cli.main(["gen", str(absent), "-o", str(tmp_path / "h.h")]) == 2
    assert capsys.readouterr().err == f"avrpid: error: {absent}: cannot read: No such file or directory\n"
    assert not (tmp_path / "h.h").exists()


def _refused(capsys: pytest.CaptureFixture[str], arguments: list[str], fragment: str) -> None:
    assert cli.main(arguments) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("avrpid: error: ") and fragment in lines[0], lines


def test_binary_config_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "config.toml"
    source.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    _refused(capsys, ["gen", str(source), "-o", str(tmp_path / "h.h")], "not a UTF-8 text file")
    _refused(capsys, ["check", str(source)], "not a UTF-8 text file")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["config.toml"]


def test_output_equal_to_the_input_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    source = write(tmp_path, VALID, "my.toml")
    (tmp_path / "link.toml").symlink_to(source)
    monkeypatch.chdir(tmp_path)
    for output in ("my.toml", str(source), "./my.toml", "link.toml"):
        _refused(capsys, ["gen", "my.toml", "-o", output], "is the configuration itself")
    assert source.read_text() == textwrap.dedent(VALID)


def test_output_directory_must_exist(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = write(tmp_path, VALID)
    _refused(capsys, ["gen", str(source), "-o", str(tmp_path / "missing" / "dir" / "x.h")], "does not exist")
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("directory", ["a*", "a*/b", 'q"uote', "back\\slash", "new\nline", "tri??/graph",
                                       "x/*nested", "ünï", "end\\"])
def test_header_compiles_and_records_any_config_path(tmp_path: Path, directory: str) -> None:
    folder = tmp_path / directory
    folder.mkdir(parents=True)
    source = write(folder, VALID)
    output = tmp_path / "pid_config.h"
    assert cli.main(["gen", str(source), "-o", str(output)]) == 0
    text = output.read_text()
    recorded = header.c_string(str(source))
    assert f'from "{recorded}"' in text and f"avrpid gen {recorded} -o" in text
    # The C compiler reads the recorded text back as the path: the escapes are C's.
    probe = tmp_path / "probe.c"
    probe.write_text(f'#include <stdio.h>\nint main(void) {{ fputs("{recorded}", stdout); return 0; }}\n')
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", str(probe), "-o", str(tmp_path / "probe")], check=True)
    assert subprocess.run([str(tmp_path / "probe")], capture_output=True, check=True).stdout == str(source).encode()
    result = _compile_with(text, tmp_path)
    assert result.returncode == 0, result.stderr
    newer_api = (INCLUDE / "pid.h").read_text().replace("#define PID_API_VERSION 3", "#define PID_API_VERSION 4")
    (tmp_path / "mismatch").mkdir()
    mismatch = _compile_with(text, tmp_path / "mismatch", pid_h_override=newer_api)
    assert mismatch.returncode != 0 and f"Regenerate with: avrpid gen {recorded} -o" in mismatch.stderr


def test_check_prints_the_factors_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = write(tmp_path, VALID)
    assert cli.main(["check", str(source)]) == 0
    out = capsys.readouterr().out
    assert "PID_I_FACTOR" in out and "13107" in out and "(-0.002 %, 14 bits)" in out
    assert sorted(path.name for path in tmp_path.iterdir()) == ["config.toml"]
    _refused(capsys, ["check", str(write(tmp_path, VALID.replace("kp = 2.0", "kp = -1"), "bad.toml"))],
             "pid.kp: must be >= 0")


def test_help_points_to_the_configuration_docs(capsys: pytest.CaptureFixture[str]) -> None:
    for arguments in (["--help"], ["gen", "--help"], ["check", "--help"]):
        with pytest.raises(SystemExit):
            cli.main(arguments)
        assert cli.DOCS in capsys.readouterr().out
    assert (REPO / cli.DOCS).is_file()


def test_integral_time_below_the_sample_period_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = write(tmp_path, VALID.replace("ti = 0.05", "ti = 0.002"))
    assert cli.main(["gen", str(source), "-o", str(tmp_path / "pid_config.h")]) == 0
    error = capsys.readouterr().err
    assert "avrpid: warning:" in error and "pid.ti: Ti = 0.002 s is below the sample period" in error


@pytest.mark.parametrize(("target", "period"), [
    ('mcu = "atmega2560"', 0.01), ('mcu = "atxmega128a4u"\nf_cpu = 32000000', 0.01),
    ('mcu = "atmega328p"\nf_cpu = 1000000', 1e-4),
])
def test_targets_and_periods_the_demo_cannot_time_still_generate(tmp_path: Path, target: str, period: float) -> None:
    text = VALID.replace("sample_period = 0.01", f"sample_period = {period}") + f"[target]\n{target}\n"
    assert cli.main(["gen", str(write(tmp_path, text)), "-o", str(tmp_path / "pid_config.h")]) == 0


def test_console_script_reports_errors_with_exit_status_2(tmp_path: Path) -> None:
    source = write(tmp_path, VALID.replace("kp = 2.0", "kp = -1"))
    result = subprocess.run(["avrpid", "gen", str(source), "-o", str(tmp_path / "h.h")],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert "pid.kp: must be >= 0" in result.stderr


def test_quantisation_above_one_percent_is_an_error_unless_allowed(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Ki·T = 2·0.01/1.5e11 = 1.3333e-13: at the finest scale, 2^45 (F = 13, 32 bits finer), 4.6912 -> 5,
    # +6.58 %. (With the example's D factor 4·2^13 would not fit int16, and F = 12 gives 2.35 -> 2.)
    source = write(tmp_path, VALID.replace("td = 0.02\n", "").replace("ti = 0.05", "ti = 1.5e11"))
    output = tmp_path / "pid_config.h"
    _refused(capsys, ["gen", str(source), "-o", str(output)], "pid.ti: I factor")
    assert not output.exists()
    assert cli.main(["gen", str(source), "-o", str(output), "--allow-coarse"]) == 0
    error = capsys.readouterr().err
    assert "avrpid: warning:" in error and "pid.ti" in error and "+6.58 %" in error and "--allow-coarse" in error


# AVR221 Table 2-1 applied by hand to Kc = 2, Pc = 0.5 s at T = 0.01 s, as (Kp, Ki·T, Kd/T):
#   P:   Kp = 1.0
#   PI:  Kp = 0.9, Ti = 0.425 s              -> Ki·T = 0.9·0.01/0.425 = 0.0211765
#   PD:  Kp = 1.3, Td = 0.06 s               -> Kd/T = 1.3·0.06/0.01 = 7.8
#   PID: Kp = 1.3, Ti = 0.25 s, Td = 0.06 s  -> Ki·T = 0.052, Kd/T = 7.8
@pytest.mark.parametrize(("controller", "expected"), [
    ("P", (1.0, 0.0, 0.0)), ("PI", (0.9, 0.9 * 0.01 / 0.425, 0.0)), ("PD", (1.3, 0.0, 7.8)),
    ("PID", (1.3, 0.052, 7.8)),
])
def test_ziegler_nichols_rows(controller: str, expected: tuple[float, float, float]) -> None:
    derived = derive(f"""
        [pid]
        sample_period = 0.01
        [pid.ziegler_nichols]
        controller = "{controller}"
        kc = 2.0
        pc = 0.5
    """)
    for factor, physical in zip(derived.factors, expected):
        assert factor.physical == pytest.approx(physical, rel=1e-12)
        # A full int16 integral leaves I 9 bits here (2^14 is the finest scale it fits), still within 0.1 %.
        assert factor.value == 0 if physical == 0 else abs(factor.relative_error) < 1e-3


@pytest.mark.parametrize(("kp", "p_factor"), [
    (2.5 / 128, 3),  # exactly x.5: to nearest, upward (Python's round() would give 2)
    (3.5 / 128, 4),
    (2.49 / 128, 2),
    (2.51 / 128, 3),
])
def test_factors_round_to_nearest(kp: float, p_factor: int) -> None:
    assert factors.round_half_up(128 * kp) == p_factor
    # At the scale the generator picks, the factor is the rounded value there, to nearest as well.
    chosen = derive(f"[pid]\nsample_period = 1\nkp = {kp!r}\n").factors[0]
    assert chosen.value == factors.round_half_up(kp * 2.0**chosen.shift) and chosen.fine_enough


def test_parallel_gains_give_the_same_factors_as_times() -> None:
    # ki = Kp/Ti = 40 /s and kd = Kp·Td = 0.04 s are the example's gains in parallel form.
    parallel = derive("[pid]\nsample_period = 0.01\nkp = 2.0\nki = 40.0\nkd = 0.04\n")
    standard = derive("[pid]\nsample_period = 0.01\nkp = 2.0\nti = 0.05\ntd = 0.02\n")
    assert [factor.value for factor in parallel.factors] == [factor.value for factor in standard.factors]


def test_integral_limits_default_to_the_output_range() -> None:
    assert derive(VALID.replace("min = 0", "min = -2000")).integral_limits == (-2000, 1023)
    assert derive(VALID.replace("min = 0", "min = -2000") + "max_i_term = 100\n").integral_limits == (-100, 100)
    derived = derive(VALID)
    assert derived.integral_range == (0, 1023 << derived.layout.integral_shift)


def test_setpoint_weights_widen_the_integral_limits_to_what_steady_state_needs() -> None:
    # At r = y, u = s·Kp·(b − 1)·y + integral. Kp = 2, b = 0, y in 0..1023: direct needs
    # 0 + 2·0 .. 1023 + 2·1023 = 0..3069; reverse 0 − 2·1023 .. 1023 − 0 = −2046..1023.
    on_measurement = VALID.replace("td = 0.02", "td = 0.02\nb = 0") + "[input]\nmin = 0\nmax = 1023\n"
    assert derive(on_measurement).integral_limits == (0, 3069)
    reverse = on_measurement.replace("b = 0", 'b = 0\ndirection = "reverse"')
    assert derive(reverse).integral_limits == (-2046, 1023)
    # b = 0.5 halves the shift; without [input] the whole int16 range is assumed.
    assert derive(VALID.replace("td = 0.02", "td = 0.02\nb = 0.5")).integral_limits == (-32768, 1023 + 32767)


# The example's gains (Kp = 2, Ti = 0.05 s, Td = 0.02 s) from 100 µs to 10 s.
@pytest.mark.parametrize("period", [0.0001, 0.001, 0.01, 0.1, 1.0, 10.0])
def test_every_factor_keeps_twelve_significant_bits_at_any_sample_time(period: float) -> None:
    derived = derive(VALID.replace("sample_period = 0.01", f"sample_period = {period}"))
    for factor in derived.factors:
        assert factor.value == factor.exact or factor.value >= 2048, factor
        assert abs(factor.relative_error) < 2**-12, factor
    # No quantisation warning; from T = 0.1 s on, Ti = 0.05 s is below T, which earns its own.
    assert [warning for warning in derived.warnings if "below the sample period" not in warning] == []
    assert bool(derived.warnings) == (period > 0.05)


def test_avr221_scaling_is_kept_where_it_is_exact_enough() -> None:
    # Kp = 1, Ti = 0.2 s, Td = 0.05 s at T = 0.1 s: 128, 64, 64, all exact: AVR221's factors, unshifted.
    derived = derive("[pid]\nsample_period = 0.1\nkp = 1.0\nti = 0.2\ntd = 0.05\n")
    assert derived.layout == model.Layout()
    assert [factor.value for factor in derived.factors] == [128, 64, 64]


def test_structure_options_reach_the_layout_and_factors() -> None:
    derived = derive(VALID.replace("td = 0.02", 'td = 0.02\nb = 0.5\nc = 1.0\nn = 8\ndirection = "reverse"')
                     + "[input]\nmin = 0\nmax = 1023\n[anti_windup]\nmethod = \"back-calculation\"\ntt = 0.04\n")
    layout = derived.layout
    assert (layout.setpoint_weight_p, layout.setpoint_weight_d, layout.reverse) == ("fraction", "one", True)
    assert layout.derivative_filter and layout.back_calculation and not layout.runs_assembly_kernel
    by_name = {factor.name: factor.value for factor in derived.factors}
    # b·P = 0.5·256; filter T/(T + Td/N) = 0.01/(0.01 + 0.0025) = 0.8 -> 52428.8; T/Tt = 0.25 -> 16384.
    assert by_name == {"P": 256, "I": 13107, "D": 512, "Pb": 128, "filter": 52429, "tracking": 16384}
    assert derive(VALID.replace("td = 0.02", "td = 0.02\nb = 0")).layout.setpoint_weight_p == "zero"
    # Back-calculation's default tracking time is sqrt(Ti·Td) = sqrt(0.05·0.02) = 0.0316 s.
    default_tt = derive(VALID + "[anti_windup]\nmethod = \"back-calculation\"\n")
    assert default_tt.factor("tracking").value == factors.round_half_up(65536 * 0.01 / (0.05 * 0.02) ** 0.5)


def _compile_with(header: str, tmp_path: Path, pid_h_override: str | None = None) -> subprocess.CompletedProcess:
    (tmp_path / "pid_config.h").write_text(header)
    include = tmp_path if pid_h_override is not None else INCLUDE
    if pid_h_override is not None:
        (tmp_path / "pid.h").write_text(pid_h_override)
    (tmp_path / "use.c").write_text('#include "pid.h"\nint main(void) { return 0; }\n')
    return subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{include}", f"-I{tmp_path}",
                           "-fsyntax-only", str(tmp_path / "use.c")], capture_output=True, text=True, check=False)


def test_header_compiles_and_its_initialiser_fills_pid_params_t(tmp_path: Path) -> None:
    (tmp_path / "pid_config.h").write_text(GOLDEN.read_text())
    (tmp_path / "use.c").write_text(textwrap.dedent("""\
        #include "pid.h"
        static const pid_params_t params = PID_PARAMS_INIT;
        int main(void)
        {
            return params.p_factor == 256 && params.i_factor == 13107 && params.d_factor == 512
                && params.output_min == 0 && params.output_max == 1023 && params.integral_min == 0
                && params.integral_max == 33521664L ? 0 : 1;
        }
    """))
    result = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{INCLUDE}", f"-I{tmp_path}",
                             str(tmp_path / "use.c"), "-o", str(tmp_path / "use")],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert subprocess.run([str(tmp_path / "use")], check=False).returncode == 0


def test_version_mismatch_tells_the_user_to_regenerate(tmp_path: Path) -> None:
    newer_api = (INCLUDE / "pid.h").read_text().replace("#define PID_API_VERSION 3", "#define PID_API_VERSION 4")
    assert newer_api != (INCLUDE / "pid.h").read_text()
    result = _compile_with(GOLDEN.read_text(), tmp_path, pid_h_override=newer_api)
    assert result.returncode != 0
    assert "Regenerate with: avrpid gen firmware/config/default.toml" in result.stderr


@pytest.mark.parametrize(("macro", "value", "message"), [
    ("PID_P_FACTOR", "40000", "PID_P/I/D_FACTOR must be 0..32767"),
    ("PID_OUTPUT_MAX", "-5", "PID_OUTPUT_MIN must be below PID_OUTPUT_MAX"),
    ("PID_L0_SUM_SHIFT", "20", "scaling is not one avrpid supports"),
    ("PID_INTEGRAL_MAX", "999999999L", "PID_INTEGRAL_MIN/MAX must be ordered"),
])
def test_hand_edits_outside_the_accepted_range_fail_to_compile(tmp_path: Path, macro: str, value: str,
                                                                message: str) -> None:
    edited, count = re.subn(rf"^(#define {macro} +)\S+", rf"\g<1>{value}", GOLDEN.read_text(), flags=re.MULTILINE)
    assert count == 1
    result = _compile_with(edited, tmp_path)
    assert result.returncode != 0 and message in result.stderr


@pytest.mark.parametrize("macro", [macro.name_for(0) for macro in macros.LAYOUT_MACROS])
def test_a_header_without_a_layout_macro_names_it(tmp_path: Path, macro: str) -> None:
    stale, count = re.subn(rf"^#define {macro} .*\n", "", GOLDEN.read_text(), flags=re.MULTILINE)
    assert count == 1
    result = _compile_with(stale, tmp_path)
    assert result.returncode != 0
    assert f"pid_config.h does not define {macro}: regenerate it with avrpid gen" in result.stderr


def test_library_version_is_one_number_everywhere() -> None:
    from avrpid import __version__

    text = (INCLUDE / "pid.h").read_text()
    parts = [re.search(rf"^#define AVRPID_VERSION_{part} (\d+)$", text, re.MULTILINE) for part in
             ("MAJOR", "MINOR", "PATCH")]
    assert ".".join(part.group(1) for part in parts if part) == __version__
    assert f"## {__version__}" in (REPO / "CHANGELOG.md").read_text()
