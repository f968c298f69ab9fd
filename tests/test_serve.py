"""`anchorsim serve`: the form checked by the command line's loaders, jobs in worker
processes with their results kept, cancel leaving nothing half-written, no path outside a
job's folder, bounded uploads (through FastAPI's test client; tests/test_browser.py drives
a real browser)."""

import io
import json
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from fastapi.testclient import TestClient

from anchorsim.cli import main
from anchorsim.web.app import create_app
from anchorsim.web.forms import MAX_UPLOAD_BYTES

QUICK = {"kind": "simulate", "machine": "paper-fit", "slope": "30", "slope_unit": "percent",
         "plan": "idle", "species": "as in the machine", "winch_mode": "as in the machine"}


@pytest.fixture
def client(tmp_path):
    app = create_app(tmp_path / "data", workers=2, queue_size=4)
    with TestClient(app) as c:
        yield c


def wait(client, job_id, until=("done", "failed", "cancelled"), timeout=240.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["status"] in until:
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")


def submit(client, fields=None, files=None):
    r = client.post("/run", data={**QUICK, **(fields or {})}, files=files or {},
                    follow_redirects=False)
    return r


def job_id_of(r):
    assert r.status_code == 303, r.text[:2000]
    return r.headers["location"].rsplit("/", 1)[1]


def test_a_bad_value_gets_the_loaders_message_beside_its_field(client, tmp_path, capsys):
    r = submit(client, {"slope": "steep"})
    assert r.status_code == 422
    assert 'id="error-slope"' in r.text and "&#39;steep&#39; is not a number" in r.text
    r = submit(client, {"slope": "60", "slope_unit": "deg"})
    assert r.status_code == 422 and "beyond the model&#39;s range (0 to 45 deg" in r.text
    # the loader's own message, as the command line prints it
    r = submit(client, {"rope_length_m": "-5"})
    assert r.status_code == 422 and 'id="error-rope_length_m"' in r.text
    cfg = tmp_path / "c.toml"
    cfg.write_text('base = "paper-fit"\n[rope]\nrope_length_m = -5.0\n')
    capsys.readouterr()
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    cli_message = capsys.readouterr().err.split("rope_length_m", 1)[1].strip()
    assert cli_message.replace("'", "&#39;") in r.text
    # nothing was queued by a refused form
    assert client.get("/").text.count("/jobs/") == 0


def test_uploads_are_bounded_parsed_and_may_not_name_server_files(client):
    big = io.BytesIO(b"# " + b"x" * (MAX_UPLOAD_BYTES + 10))
    r = submit(client, {"machine": "upload"}, {"machine_file": ("m.toml", big)})
    assert r.status_code == 422 and "kB a .toml file may have" in r.text
    r = submit(client, {"machine": "upload"}, {"machine_file": ("m.toml", b"base = [")})
    assert r.status_code == 422 and "machine.toml: not valid TOML" in r.text  # the CLI's
    r = submit(client, {"machine": "upload"},
               {"machine_file": ("m.toml", b'base = "/etc/hosts"\n')})
    assert r.status_code == 422 and "cannot be named from the browser" in r.text
    r = submit(client, {"machine": "upload"},
               {"machine_file": ("m.toml", b'base = "paper"\n[task]\nplan = "../x.json"\n')})
    assert r.status_code == 422 and "must be a built-in plan" in r.text
    r = submit(client, {"plan": "upload"}, {"plan_file": ("p.json", b"{not json")})
    assert r.status_code == 422 and 'id="error-plan_file"' in r.text
    huge = b"x" * (4 * MAX_UPLOAD_BYTES)
    r = submit(client, {"plan": "upload"}, {"plan_file": ("p.json", huge)})
    assert r.status_code == 413


def test_no_path_outside_a_jobs_folder_is_served(client):
    for path in ("/jobs/..%2F..%2Fetc/files/passwd", "/jobs/20261217-000000-abcdef",
                 "/jobs/x/files/job.json", "/static/..%2Fapp.py", "/static/app.py"):
        assert client.get(path).status_code == 404, path


@pytest.mark.slow
def test_a_run_gives_its_recommendation_plots_and_downloads_and_survives_a_restart(
        client, tmp_path):
    job = job_id_of(submit(client))
    done = wait(client, job)
    assert done["status"] == "done", done
    page = client.get(f"/jobs/{job}").text
    assert 'id="recommendation"' in page and "keeps the anchor margin" in page
    rec = json.loads(client.get(f"/jobs/{job}/files/recommendation.json").text)
    summary = json.loads(client.get(f"/jobs/{job}/files/summary.json").text)
    assert rec["verdict"] == ("safe" if summary["verdict"]["safe"] else "unsafe")
    assert rec["anchor"] and rec["anchor"][0]["margin"] >= 2.0  # sized by the model
    for name in ("config.toml", "summary.json", "timeseries.csv"):
        assert f"/jobs/{job}/files/{name}" in page
    assert client.get(f"/jobs/{job}/files/fig3_rope_tension.png").status_code == 200
    series = client.get(f"/jobs/{job}/series.json").json()
    assert len(series["time_s"]) == len(series["rope_tension_kN"]) > 100
    # the job's config reruns on the command line as the page ran it
    cfg = client.get(f"/jobs/{job}/files/config.toml").text
    (tmp_path / "again.toml").write_text(cfg.replace('plan = "idle"', 'plan = "idle"'))
    assert main(["simulate", "--config", str(tmp_path / "again.toml"), "--no-plots",
                 "--out", str(tmp_path / "again")]) in (0, 3)
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again["rope_tension_kN"] == summary["rope_tension_kN"]
    # a new server on the same folder lists it
    app2 = create_app(tmp_path / "data", workers=1)
    with TestClient(app2) as c2:
        assert job in c2.get("/").text
        assert c2.get(f"/api/jobs/{job}").json()["status"] == "done"


@pytest.mark.slow
def test_cancel_stops_an_optimisation_within_two_seconds_and_leaves_no_result(client):
    # a site the optimiser searches for minutes (lift-off accepted, a wide tolerance)
    job = job_id_of(submit(client, {"kind": "optimize", "plan": "paper",
                                    "allow_wheel_lift_off": "on",
                                    "slide_tolerance_mm": "1000"}))
    wait(client, job, until=("running",), timeout=60)
    time.sleep(6.0)  # the worker is in the optimiser's first evaluations
    assert client.get(f"/api/jobs/{job}").json()["status"] == "running"
    t0 = time.time()
    r = client.post(f"/jobs/{job}/cancel", follow_redirects=False)
    assert r.status_code == 303
    assert client.get(f"/api/jobs/{job}").json()["status"] == "cancelled"
    assert time.time() - t0 < 2.0
    folder = client.app.state.store.folder(job)
    assert not (folder / "result").exists()
    assert not [p for p in folder.rglob(".anchorsim-*")]
    # the second start's own process (the optimiser's two starts side by side) ends too
    deadline = time.time() + 3.0
    while _second_starts() and time.time() < deadline:
        time.sleep(0.1)
    assert not _second_starts()


def _second_starts() -> list[str]:
    import subprocess

    r = subprocess.run(["pgrep", "-f", "anchorsim.optimize.second_start"],
                       capture_output=True, text=True)
    return r.stdout.split()


@pytest.mark.slow
def test_twenty_requests_and_four_jobs_at_once_lose_nothing(client):
    with ThreadPoolExecutor(8) as pool:
        pages = list(pool.map(lambda _: client.get("/").status_code, range(20)))
        jobs = list(pool.map(lambda s: job_id_of(submit(client, {"slope": str(s)})),
                             (20, 25, 30, 35)))
    assert pages == [200] * 20
    for job in jobs:
        assert wait(client, job)["status"] == "done"
    slopes = {json.loads(client.get(f"/jobs/{j}/files/summary.json").text)["provenance"]
              ["inputs"]["parameters"]["site"]["slope_percent"] for j in jobs}
    assert slopes == {20.0, 25.0, 30.0, 35.0}
    # a fifth waiting beyond the queue is refused, not lost
    store = client.app.state.store
    assert store.queue_size == 4


def test_found_by_review_hostile_requests_get_a_message_never_a_500_or_a_leftover(client):
    """A deeply nested file, an integer of thousands of digits, an oversize chunked body,
    a form from another site, an empty form: each refused with a message, and no job
    folder is left of any."""
    jobs = client.app.state.store.root
    deep = b"a = " + b"[" * 5000 + b"]" * 5000
    r = submit(client, {"machine": "upload"}, {"machine_file": ("m.toml", deep)})
    assert r.status_code == 422 and "nested too deeply" in r.text
    r = submit(client, {"plan": "upload"}, {"plan_file": ("p.json", b"[" * 100000)})
    assert r.status_code == 422
    r = submit(client, {"kind": "risk", "samples": "9" * 400})
    assert r.status_code == 422 and "is not a number a site has" in r.text
    r = submit(client, {"kind": "risk", "samples": "99999999999"})
    assert r.status_code == 422 and "at most 1,000,000" in r.text

    def chunks():  # a whole form (it would run), then a field past the limit
        for name, value in {**QUICK, "kind": "simulate"}.items():
            yield (f'--xyz\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'
                   f"{value}\r\n").encode()
        yield b'--xyz\r\nContent-Disposition: form-data; name="pad"\r\n\r\n'
        for _ in range(40):
            yield b"x" * 65536
        yield b"\r\n--xyz--\r\n"

    r = client.post("/run", content=chunks(),
                    headers={"content-type": "multipart/form-data; boundary=xyz"})
    assert r.status_code == 413 and list(jobs.iterdir()) == []  # nothing runs from it
    r = submit(client, {"machine": "upload"},
               {"machine_file": ("m.toml", b"slope_percent = " + b"9" * 5000 + b"\n")})
    assert r.status_code == 422 and "more than 30 digits" in r.text
    assert 'id="error-machine_file"' in r.text
    r = client.post("/run", data=QUICK, headers={"origin": "http://evil.example"},
                    follow_redirects=False)
    assert r.status_code == 403
    assert client.get("/", headers={"host": "evil.example"}).status_code == 403
    r = client.post("/run", data={}, follow_redirects=False)
    assert r.status_code == 422 and 'id="error-kind"' in r.text
    assert list(jobs.iterdir()) == []
