"""What a new user, a reviewer and a fault probe tripped over (issue 24): clean refusals where a
traceback was, a swapped input and output said, the output offset printed, the help naming
every log format."""

from __future__ import annotations

import numpy as np

from heli_id.cli import cli

from test_tf import zoh_record


def test_header_only_csv_with_a_window_is_one_clean_line(runner, tmp_path):
    f = tmp_path / "header_only.csv"
    f.write_text("t [s],u1,y_elev\n")
    res = runner.invoke(cli, ["fit", "tf", str(f), "--t-start", "0.02"])
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output + res.stderr and res.exception is None or \
        isinstance(res.exception, SystemExit)
    assert res.stderr.strip() == (f"heli-id: error: {f}: no samples with --t-start 0.02 s "
                                  "(the record has no rows)")


def test_fit_help_names_mat_logs(runner):
    res = runner.invoke(cli, ["fit", "--help"], terminal_width=100)
    assert res.exit_code == 0 and "MATLAB .mat" in res.output


def _csv(path, t, u, y):
    from heli_id.io.csv import write_csv

    write_csv(path, {"t": t, "u1": u, "y_elev": y})
    return str(path)


def test_swapped_input_and_output_are_said(runner, tmp_path):
    """The output fitted from the input it drives: an exact fit with a pole past Nyquist, the
    'output' leading the 'input'; the right way round no such warning."""
    t, u, y = zoh_record(seed=3, noise=0.01)
    f = _csv(tmp_path / "r.csv", t, u, y)
    res = runner.invoke(cli, ["fit", "tf", f, "--input", "y_elev", "--output", "u1",
                              "--poles", "2", "--zeros", "1", "--no-report"])
    assert "input and output swapped? 'u1' leads 'y_elev'" in res.stderr, res.stderr
    ok = runner.invoke(cli, ["fit", "tf", f, "--poles", "2", "--zeros", "1", "--no-report"])
    assert ok.exit_code == 0 and "swapped" not in ok.stderr


def test_estimated_output_offset_is_printed_with_its_error(runner, tmp_path):
    """A record that does not start at 0: the offset is estimated (auto) and printed beside
    the fit %, the truth within its errors."""
    t, u, y = zoh_record(seed=4, noise=0.02)
    f = _csv(tmp_path / "r.csv", t, u, y + 0.7)
    res = runner.invoke(cli, ["fit", "tf", f, "--poles", "2", "--zeros", "1", "--no-report",
                              "--json"])
    import json

    d = json.loads(res.output)
    diag = d["diagnostics"]
    off, se = diag["output_offset"], diag["output_offset_stderr"]
    assert abs(off - 0.7) < 4 * se and abs(off - 0.7) < 0.05 * 0.7, (off, se)
    text = runner.invoke(cli, ["fit", "tf", f, "--poles", "2", "--zeros", "1", "--no-report"])
    line = [ln for ln in text.output.splitlines() if "output offset" in ln]
    assert line and "± " in line[0] and "estimated" in line[0], text.output
    assert np.isfinite(se) and se > 0
