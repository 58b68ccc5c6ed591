"""The validation commands: mismatch, mismatch-program, mismatch-evaluate, observability,
minimal-errors, identify (JSON documents, files, and one-line errors with exit status 2)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from machtool.cli.main import main
from machtool.errors.io import load_error_file

MACHINES = Path(__file__).resolve().parents[2] / "machines"
SECOND = str(MACHINES / "hu40t" / "errors-second.yaml")


def _json(capsys, argv) -> tuple[int, dict]:
    status = main(argv)
    return status, json.loads(capsys.readouterr().out)


def test_mismatch_json_of_the_issue_example(capsys) -> None:
    status, document = _json(capsys, ["mismatch", "hu40t", "--pattern", "3", "--point",
                                      "30 95.17 121.73", "--tool-length", "137.9", "--json"])
    assert status == 0
    assert document["pattern"] == 3
    assert document["indexations"] == [[-90.0, 0.0], [90.0, 180.0]]
    assert document["columns"] == ["EA0B", "EC0B", "EX0C", "EA0C", "EB0C", "EB0Z", "EA0Y",
                                   "EC0Y"]
    delta = np.array(document["delta_jacobian"])
    assert delta.shape == (6, 8)
    # y = +95.17 mm: the y lever arms of §4.6 with the opposite sign (see the README notes)
    np.testing.assert_allclose(delta[2], [-190.34, 0, 2, 0, 243.46, 0, 190.34, 0], atol=1e-9)
    assert "predicted_mismatch" not in document


def test_mismatch_with_errors_and_all_patterns(capsys) -> None:
    status, document = _json(capsys, ["mismatch", "--pattern", "all", "--errors", SECOND,
                                      "--json"])
    assert status == 0
    patterns = document["patterns"]
    assert [p["pattern"] for p in patterns] == list(range(1, 8))
    for p in patterns:
        predicted, exact = p["predicted_mismatch"], p["exact_mismatch"]
        assert set(predicted) == {"EXV", "EYV", "EZV", "EAV", "EBV", "ECV"}
        # Eq. 4-7 is first order: the exact mismatch agrees within 0.1 %
        assert predicted["EZV"] == pytest.approx(exact["EZV"], rel=1e-3, abs=1e-3)
    # pattern 3 with the second set: 2·EX0C + 243.46 mm/rad·EB0C + 190.34·(EA0B − EA0Y)
    ezv = 2 * -102 + 243.46e-3 * 4 + 190.34e-3 * (-1 - 24)
    assert patterns[2]["predicted_mismatch"]["EZV"] == pytest.approx(ezv, abs=1e-3)


@pytest.mark.parametrize(("argv", "message"), [
    (["mismatch", "--pattern", "8"], "unknown mismatch pattern"),
    (["mismatch", "--pattern", "3", "--point", "1 2"], "--point '1 2': invalid"),
    (["mismatch", "--pattern", "3", "--point", "0 0 400"], "cannot reach the point"),
    (["observability", "--search", "EX0X"], "--search 'EX0X': invalid"),
    (["mismatch"], "--pattern None: invalid"),
    (["mismatch", "--user-pattern", "-90 0 90"], "--user-pattern '-90 0 90': invalid"),
    (["mismatch", "--user-pattern", "-90 0 90 180"], "--point None: invalid"),
    (["mismatch", "--user-pattern", "-90 0 1 90 180 2", "--point", "1 2 3"],
     "3 rotary values per half (valid: 2 per half, for the rotary axes B C"),
    (["mismatch", "--user-pattern", "-90 0 90 0", "--point", "1 2 3"],
     "an end mill would not cut one slot"),
])
def test_bad_input_is_one_line_and_status_2(capsys, argv, message) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("machtool: error: ") and message in err[0]


def test_program_evaluate_identify_round_trip(tmp_path, capsys) -> None:
    """mismatch-program → (probe: the plan with the predicted bottom steps on U) →
    mismatch-evaluate → identify → an error file compensate accepts."""
    assert main(["mismatch-program", "--patterns", "1-7", "--errors", SECOND,
                 "-o", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["verify", "hu40t", "--errors", SECOND, "--original",
                 str(tmp_path / "mismatch-C.nc"), "--compensated",
                 str(tmp_path / "mismatch-C.comp.nc"), "--tool-table",
                 str(tmp_path / "tools.yaml")]) == 0
    capsys.readouterr()
    _, mismatch = _json(capsys, ["mismatch", "--pattern", "all", "--errors", SECOND, "--json"])
    steps = {str(p["pattern"]): p["predicted_mismatch"] for p in mismatch["patterns"]}
    with open(tmp_path / "probing-plan.csv", encoding="utf-8") as stream:
        rows = list(csv.reader(stream))
    for row in rows[1:]:
        if row[0].endswith("U") and row[1] == "2":
            component = "EZV" if row[2].startswith("bottom") else "EXV"
            axis = 5 if component == "EZV" else 3  # z along the bottom's k, x along the wall's i
            row[axis] = str(float(row[axis]) - steps[row[0][:-1]][component] * 1e-3)
    probed = tmp_path / "probed.csv"
    with open(probed, "w", encoding="utf-8", newline="") as stream:
        csv.writer(stream).writerows(rows)
    status, evaluation = _json(capsys, ["mismatch-evaluate", str(probed), "--json",
                                        "--plot", str(tmp_path / "fig.svg")])
    assert status == 0 and (tmp_path / "fig.svg").is_file()
    for r in evaluation["results"]:
        assert r["uncompensated"] == pytest.approx(steps[r["pattern"]][r["component"]],
                                                   abs=1e-4)
    output = tmp_path / "identified.yaml"
    status, identified = _json(capsys, ["identify", "--probed", str(probed), "-o", str(output),
                                        "--json"])
    assert status == 0
    values = {e["name"]: e for e in identified["errors"]}
    assert values["EX0C"]["identifiable"] and values["EX0C"]["value"] == pytest.approx(-102,
                                                                                     abs=0.01)
    assert not values["EB0Z"]["identifiable"]
    assert load_error_file(output).link_errors["EX0C"] == pytest.approx(-102e-6, abs=1e-11)
    assert main(["compensate", "hu40t", "--errors", str(output), "--gcode",
                 str(MACHINES / "hu40t" / "slot.nc"), "-o", str(tmp_path / "slot.comp.nc"),
                 "--quiet"]) == 0


def test_identify_from_a_mismatch_table_and_bad_tables(tmp_path, capsys) -> None:
    table = tmp_path / "mismatches.csv"
    table.write_text("pattern,component,mismatch\n3,EZV,-204\n1,EZV,-204\n7,EZV,-204\n",
                     encoding="utf-8")
    status, document = _json(capsys, ["identify", "--mismatches", str(table), "--json"])
    assert status == 0 and document["rank"] >= 1
    table.write_text("pattern,component,mismatch\n3,EZV,abc\n", encoding="utf-8")
    assert main(["identify", "--mismatches", str(table)]) == 2
    assert "mismatches.csv:2: mismatch 'abc' is not a finite number" in capsys.readouterr().err
    assert main(["identify", "--mismatches", str(table), "-o", str(table)]) == 2
    assert "never overwrites an input" in capsys.readouterr().err


def test_a_user_pattern_that_sees_eb0z(capsys) -> None:
    """The search's find as a user pattern: a flank cut B−90 C135 / B−90 C315 measured on its
    wall; stacked with patterns 1–5 it makes EB0Z identifiable."""
    user = ["--user-pattern", "-90 135 -90 315", "--process", "flank", "--measure", "EXV",
            "--point", "100 -100 200", "--tool-length", "137.9"]
    status, document = _json(capsys, ["mismatch", *user, "--json"])
    assert status == 0 and document["pattern"] == "user" and document["measured"] == ["EXV"]
    z1, z2 = (h[2] for h in document["axes"]["halves"])
    eb0z = document["columns"].index("EB0Z")
    assert document["delta_jacobian"][0][eb0z] == pytest.approx(z1 - z2, abs=1e-9)
    status, document = _json(capsys, ["observability", "--patterns", "1-5", *user, "--json"])
    assert status == 0 and "EB0Z" in document["identifiable"]


def test_observability_and_minimal_errors_json(capsys) -> None:
    status, document = _json(capsys, ["observability", "--patterns", "1-5", "--search", "EB0Z",
                                      "--json"])
    assert status == 0 and document["rank"] == 5
    assert document["search"]["found"] and document["search"]["component"] == "EXV"
    status, document = _json(capsys, ["minimal-errors", "xyzac-trt", "--samples", "30",
                                      "--json"])
    assert status == 0 and document["rank"] == 20 and len(document["minimal_set"]) == 8
    assert document["machine_file_set_is_minimal"] is True


def test_evaluate_reports_a_missing_half(tmp_path, capsys) -> None:
    probed = tmp_path / "probed.csv"
    probed.write_text("slot,half,point,x,y,z\n3R,1,bottom-1,0,0,0\n3R,2,bottom-1,0,0,0\n"
                      "3U,1,bottom-1,0,0,0\n", encoding="utf-8")
    assert main(["mismatch-evaluate", str(probed)]) == 2
    err = capsys.readouterr().err
    assert "slot 3U: bottom points of half 1 only, none of half 2" in err
