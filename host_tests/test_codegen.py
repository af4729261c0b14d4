"""avrpid gen: the golden header, validation errors, Ziegler-Nichols, rounding and safe writing."""

from __future__ import annotations

import re
import subprocess
import textwrap
from pathlib import Path

import pytest

from avrpid import cli, config, factors
from avrpid.paths import INCLUDE, REPO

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
    # 128·2 = 256; 128·2·0.01/0.05 = 51.2 -> 51; 128·2·0.02/0.01 = 512; 128·1023 = 130944.
    text = GOLDEN.read_text()
    expected = {"PID_P_FACTOR": "256", "PID_I_FACTOR": "51", "PID_D_FACTOR": "512",
                "PID_MAX_I_TERM": "130944L", "PID_OUTPUT_MIN": "0", "PID_OUTPUT_MAX": "1023",
                "PID_SAMPLE_PERIOD_US": "10000UL", "PID_MAX_SUM_ERROR": "2567L"}
    for name, value in expected.items():
        assert re.search(rf"^#define {name} +{value} +/\*", text, re.MULTILINE), name
    assert "(-0.391 %)" in text  # 51 / 51.2 − 1


def test_generation_is_deterministic_and_rewrites_only_on_change(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    source = write(tmp_path, VALID)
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
    ("P factor beyond int16", VALID.replace("kp = 2.0", "kp = 300.0"), "pid.kp", "exceeds 32767"),
    ("D factor beyond int16", VALID.replace("td = 0.02", "td = 20.0"), "pid.td", "exceeds 32767"),
    ("I factor rounds to 0", VALID.replace("ti = 0.05", "ti = 1000.0"), "pid.ti", "rounds to 0"),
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
    ("oversized max_i_term", VALID + "max_i_term = 3000000\n", "output.max_i_term", "at most 2097152"),
    ("unknown MCU", VALID + "[target]\nmcu = \"atmega8\"\n", "target.mcu", "unsupported MCU"),
    ("excessive f_cpu", VALID + "[target]\nf_cpu = 40000000\n", "target.f_cpu", "must be 1..20000000"),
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


def test_missing_config_file_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["gen", str(tmp_path / "absent.toml"), "-o", str(tmp_path / "h.h")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert not (tmp_path / "h.h").exists()


def test_console_script_reports_errors_with_exit_status_2(tmp_path: Path) -> None:
    source = write(tmp_path, VALID.replace("kp = 2.0", "kp = -1"))
    result = subprocess.run(["avrpid", "gen", str(source), "-o", str(tmp_path / "h.h")],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert "pid.kp: must be >= 0" in result.stderr


def test_quantisation_above_one_percent_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 128·2·0.01/0.5 = 5.12 -> 5: −2.34 %.
    source = write(tmp_path, VALID.replace("ti = 0.05", "ti = 0.5"))
    assert cli.main(["gen", str(source), "-o", str(tmp_path / "pid_config.h")]) == 0
    error = capsys.readouterr().err
    assert "avrpid: warning:" in error and "pid.ti" in error and "-2.34 %" in error


# AVR221 Table 2-1 applied by hand to Kc = 2, Pc = 0.5 s at T = 0.01 s:
#   P:   Kp = 1.0                            -> P 128
#   PI:  Kp = 0.9, Ti = 0.425 s              -> P 115.2 -> 115, I 2.71 -> 3
#   PD:  Kp = 1.3, Td = 0.06 s               -> P 166.4 -> 166, D 998.4 -> 998
#   PID: Kp = 1.3, Ti = 0.25 s, Td = 0.06 s  -> P 166, I 6.656 -> 7, D 998
@pytest.mark.parametrize(("controller", "expected"), [
    ("P", (128, 0, 0)), ("PI", (115, 3, 0)), ("PD", (166, 0, 998)), ("PID", (166, 7, 998)),
])
def test_ziegler_nichols_rows(controller: str, expected: tuple[int, int, int]) -> None:
    derived = derive(f"""
        [pid]
        sample_period = 0.01
        [pid.ziegler_nichols]
        controller = "{controller}"
        kc = 2.0
        pc = 0.5
    """)
    assert tuple(factor.value for factor in derived.factors) == expected


@pytest.mark.parametrize(("kp", "p_factor"), [
    (2.5 / 128, 3),  # exactly x.5: to nearest, upward (Python's round() would give 2)
    (3.5 / 128, 4),
    (2.49 / 128, 2),
    (2.51 / 128, 3),
])
def test_factors_round_to_nearest(kp: float, p_factor: int) -> None:
    assert derive(f"[pid]\nsample_period = 1\nkp = {kp!r}\n").factors[0].value == p_factor


def test_parallel_gains_give_the_same_factors_as_times() -> None:
    # ki = Kp/Ti = 40 /s and kd = Kp·Td = 0.04 s are the example's gains in parallel form.
    parallel = derive("[pid]\nsample_period = 0.01\nkp = 2.0\nki = 40.0\nkd = 0.04\n")
    standard = derive("[pid]\nsample_period = 0.01\nkp = 2.0\nti = 0.05\ntd = 0.02\n")
    assert [factor.value for factor in parallel.factors] == [factor.value for factor in standard.factors]


def test_max_i_term_defaults_to_the_larger_output_limit() -> None:
    assert derive(VALID.replace("min = 0", "min = -2000")).max_i_term == 128 * 2000
    assert derive(VALID + "max_i_term = 100\n").max_i_term == 128 * 100


def _compile_with(header: str, tmp_path: Path, pid_h_override: str | None = None) -> subprocess.CompletedProcess:
    (tmp_path / "pid_config.h").write_text(header)
    include = tmp_path if pid_h_override is not None else INCLUDE
    if pid_h_override is not None:
        (tmp_path / "pid.h").write_text(pid_h_override)
    (tmp_path / "use.c").write_text('#include "pid_config.h"\nint main(void) { return 0; }\n')
    return subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{include}", f"-I{tmp_path}",
                           "-fsyntax-only", str(tmp_path / "use.c")], capture_output=True, text=True, check=False)


def test_header_compiles_and_its_initialiser_fills_pid_params_t(tmp_path: Path) -> None:
    (tmp_path / "pid_config.h").write_text(GOLDEN.read_text())
    (tmp_path / "use.c").write_text(textwrap.dedent("""\
        #include "pid_config.h"
        static const pid_params_t params = PID_PARAMS_INIT;
        int main(void)
        {
            return params.p_factor == 256 && params.i_factor == 51 && params.d_factor == 512
                && params.output_min == 0 && params.output_max == 1023 && params.max_i_term == 130944L ? 0 : 1;
        }
    """))
    result = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{INCLUDE}", f"-I{tmp_path}",
                             str(tmp_path / "use.c"), "-o", str(tmp_path / "use")],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert subprocess.run([str(tmp_path / "use")], check=False).returncode == 0


def test_version_mismatch_tells_the_user_to_regenerate(tmp_path: Path) -> None:
    newer_api = (INCLUDE / "pid.h").read_text().replace("#define PID_API_VERSION 1", "#define PID_API_VERSION 2")
    result = _compile_with(GOLDEN.read_text(), tmp_path, pid_h_override=newer_api)
    assert result.returncode != 0
    assert "Regenerate with: avrpid gen firmware/config/default.toml" in result.stderr


@pytest.mark.parametrize(("edit", "message"), [
    (("#define PID_P_FACTOR                   256", "#define PID_P_FACTOR                   40000"),
     "PID_P/I/D_FACTOR must be 0..32767"),
    (("#define PID_OUTPUT_MAX                 1023", "#define PID_OUTPUT_MAX                 -5"),
     "PID_OUTPUT_MIN must be below PID_OUTPUT_MAX"),
])
def test_hand_edits_outside_the_accepted_range_fail_to_compile(tmp_path: Path, edit: tuple[str, str],
                                                                message: str) -> None:
    original, replacement = edit
    assert original in GOLDEN.read_text()
    result = _compile_with(GOLDEN.read_text().replace(original, replacement), tmp_path)
    assert result.returncode != 0 and message in result.stderr
