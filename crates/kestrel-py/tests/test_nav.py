"""kestrel.nav.run on drive_0708 equals the CLI's solution.csv (same
set-up and options), on files and on arrays from the readers."""

import json
import subprocess

import numpy as np
import pytest

import kestrel
from kestrel import nav

# Decimals of each solution.csv column (kestrel_csv::format_solution).
DECIMALS = [4, 10, 10, 4, 4, 4, 4, 5, 5, 5, 4, 4, 4, 4, 4, 4, 5, 5, 5, 3, 3, 3, 6, 6, 6]


def cli_solution(kestrel_bin, root, tmp_path, args):
    out = tmp_path / "cli"
    subprocess.run([kestrel_bin, "run", *args, "--out", str(out), "--quiet"], cwd=root,
                   check=True, capture_output=True)
    text = (out / "solution.csv").read_text().splitlines()
    header = text[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in text[1:]])
    cli_solution.summary = json.loads((out / "summary.json").read_text())
    return header, data


def assert_equals_csv(sol, header, data):
    assert list(header) == list(nav.COLUMNS)
    assert len(sol["t_s"]) == data.shape[0]
    for k, name in enumerate(header):
        half = 0.5 * 10.0 ** -DECIMALS[k]
        # The CSV rounds to its decimals: equal within half a unit of the last one.
        diff = np.abs(sol[name] - data[:, k])
        assert np.all(diff <= half * (1 + 1e-6) + 1e-12 * np.abs(data[:, k])), (name, diff.max())


CASES = {
    "paper protocol": ["--gnss-interval", "3", "--gnss-noise", "2", "--seed", "1"],
    "all RTK, butter:2:10": ["--prefilter", "butter:2:10"],
}


@pytest.mark.parametrize("case", list(CASES))
def test_run_equals_cli(kestrel_bin, root, tmp_path, case):
    d = root / "data" / "drive_0708"
    files = ["--setup", str(d / "setup.toml"), "--imu", str(d / "imu_1934.csv"),
             "--gnss", str(d / "gnss_1934_sf.pos")]
    header, data = cli_solution(kestrel_bin, root, tmp_path, files + CASES[case])
    opts = CASES[case]
    kw = {}
    if "--gnss-interval" in opts:
        kw = {"gnss_interval": 3.0, "gnss_noise": 2.0, "seed": 1}
    if "--prefilter" in opts:
        kw = {"prefilter": "butter:2:10"}
    sol = nav.run(d / "imu_1934.csv", d / "gnss_1934_sf.pos", setup=d / "setup.toml", **kw)
    assert_equals_csv(sol, header, data)
    s = sol["summary"]
    assert s["gnss_updates"] > 0 and s["imu_samples"] > 0
    assert set(s["rms_m"]) == {"east", "north", "up", "horizontal"}
    # The like-for-like score at the fixes' epochs, as summary.json gives it:
    # only where the fixes were degraded (they are the reference otherwise).
    cli = cli_solution.summary.get("at_gnss_epochs")
    assert (cli is None) == ("--gnss-noise" not in opts)
    if cli is not None:
        at = s["at_gnss_epochs"]
        for key in ("gnss_rms_m", "rms_m"):
            for axis in ("east", "north", "up", "horizontal"):
                assert at[key][axis] == pytest.approx(cli[key][axis], rel=1e-12), (key, axis)
        assert at["rms_m"]["horizontal"] < at["gnss_rms_m"]["horizontal"]
    else:
        assert "at_gnss_epochs" not in s


def test_a_run_without_a_solution_scores_nothing(root, tmp_path):
    # The drive's first 2000 samples: the 30 s static start covers them all.
    d = root / "data" / "drive_0708"
    lines = (d / "imu_1934.csv").read_text().splitlines(keepends=True)[:2000]
    (tmp_path / "imu_1934.csv").write_text("".join(lines))
    (tmp_path / "imu_1934.csv.tag").write_bytes((d / "imu_1934.csv.tag").read_bytes())
    sol = nav.run(tmp_path / "imu_1934.csv", d / "gnss_1934_sf.pos", setup=d / "setup.toml")
    s = sol["summary"]
    assert len(sol["t_s"]) == 0
    assert "rms_m" not in s and "max_m" not in s, s
    assert s["consistency"]["nis_per_dof"] is None


def test_run_on_arrays_equals_run_on_files(root):
    d = root / "data" / "drive_0708"
    setup = d / "setup.toml"
    imu = nav.read_imu(d / "imu_1934.csv", setup)
    gnss = nav.read_gnss(d / "gnss_1934_sf.pos", setup)
    assert imu["gyro"].shape == (imu["t"].size, 3)
    a = nav.run(d / "imu_1934.csv", d / "gnss_1934_sf.pos", setup, gnss_interval=3, gnss_noise=2)
    b = nav.run(imu, gnss, setup, gnss_interval=3, gnss_noise=2)
    for c in nav.COLUMNS:
        np.testing.assert_array_equal(a[c], b[c])


def test_errors_are_kestrel_errors(root, tmp_path):
    d = root / "data" / "drive_0708"
    with pytest.raises(kestrel.KestrelError, match="cannot read"):
        nav.run(tmp_path / "missing.csv", d / "gnss_1934_sf.pos", d / "setup.toml")
    with pytest.raises(ValueError, match="bad prefilter spec"):
        nav.run(d / "imu_1934.csv", d / "gnss_1934_sf.pos", d / "setup.toml", prefilter="nope")


def test_streaming_navigator_equals_run(root):
    d = root / "data" / "drive_0708"
    setup = d / "setup.toml"
    imu = nav.read_imu(d / "imu_1934.csv", setup)
    gnss = nav.read_gnss(d / "gnss_1934_sf.pos", setup)
    # The set-up's NHC needs the mounting a calibration pass over the whole
    # recording finds, which a streaming navigator cannot make: it leaves
    # the NHC off and says so.
    batch = nav.run(imu, gnss, setup, constraints="zupt,zaru")
    n = nav.Navigator(setup)
    assert any("nhc: off in the streaming navigator" in e for e in n.events), n.events
    assert n.status == "initialising"
    # In four blocks: the fixes later than a block's last sample wait.
    t = imu["t"]
    edges = np.linspace(0, t.size, 5).astype(int)
    for a, b in zip(edges[:-1], edges[1:]):
        part = {k: imu[k][a:b] for k in ("t", "gyro", "accel")}
        sel = (gnss["t"] > (t[a - 1] if a else -np.inf)) & (gnss["t"] <= t[b - 1])
        n.push(imu=part, gnss={k: gnss[k][sel] for k in ("t", "lat", "lon", "h", "sigma",
                                                         "vel", "sigma_vel")})
    n.flush()
    assert n.status == "navigating"
    s = n.records()
    for c in nav.COLUMNS:
        np.testing.assert_array_equal(s[c], batch[c])
    assert any("Aligned" in e for e in n.events)
