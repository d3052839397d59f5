"""hcsynth report: the dossier's numbers against the commands' own JSON, number by number; its
requirements, exit codes (exit 0 when all hold: the README's report command) and bad input; the page rendered by a real browser (Chromium headless)
with no request leaving the machine."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import threading

import pytest
import yaml

from conftest import EXAMPLES, run_cli

TIMED = ("seconds", "elapsed_s", "bounds_elapsed_s", "workers")  # wall clock, and where it ran: the only keys
# that may differ (the dossier runs on a Dask worker, the commands in their process)


def _untimed(obj):
    if isinstance(obj, dict):
        return {k: _untimed(v) for k, v in obj.items() if k not in TIMED}
    if isinstance(obj, list):
        return [_untimed(v) for v in obj]
    return obj


REQUIREMENTS = [
    {"id": "SR-1", "text": "the force limit is reached by at most 60 % of the loops", "require": "p_force_limit<=0.6"},
    {"id": "SR-2", "text": "no instability over the box", "require": "certified"},
    {"id": "SR-3", "text": "nominal phase margin", "require": "phase_margin_deg.design>=45"},
    {"id": "SR-4", "text": "compiled = reference", "require": "verified"},
    {"id": "SR-5", "text": "MISRA clean", "require": "misra_clean"},
    {"id": "SR-6", "text": "small enough for the M4", "require": "flash_bytes.m4<=4096"},
    "overshoot_n.p95<=0.5",
]


def _dossier(tmp):
    """robust-hc-p5 with requirements (one of them, certified, fails: the box holds unstable loops),
    its dossier on 200 samples (--workers 1: robustness and certify on Dask), and the commands' own
    JSON of the same spec (in process)."""
    data = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())
    data["requirements"] = REQUIREMENTS
    data["simulation"]["duration"] = 2.0  # (the closed loops shorter: the same machinery, a cheaper test)
    spec = tmp / "spec.yaml"
    spec.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp / "dossier"
    code, stdout, err = run_cli("report", spec, "-o", out, "--samples", "200", "--require", "p_unstable<=1",
                                "--workers", "1", "--quiet")  # robustness and certify on a Dask LocalCluster
    own = {}
    for name, args in (("design", ("design", spec, "--json")),
                       ("robustness", ("robustness", spec, "--json", "--samples", "200", "--quiet")),
                       ("certify", ("certify", spec, "--json", "--quiet")),
                       ("verify_double", ("verify", spec, "--json", "--target", "all", "--precision", "double", "--quiet")),
                       ("verify_float", ("verify", spec, "--json", "--target", "all", "--precision", "float", "--quiet"))):
        c, o, e = run_cli(*args)
        assert c in (0, 1), e
        own[name] = json.loads(o)
    return {"code": code, "stdout": stdout, "err": err, "out": out, "spec": spec, "own": own,
            "doc": json.loads((out / "report.json").read_text())}


def test_the_dossier(tmp_path):
    """One dossier (it costs a report and the commands it is checked against), every check on it."""
    dossier = _dossier(tmp_path)
    _numbers_are_the_commands_own(dossier)
    _each_requirement_traces_to_its_evidence(dossier)
    _names_what_ships(dossier)
    _renders_in_chromium_with_every_section_and_no_request(dossier, tmp_path / "browser")


def _numbers_are_the_commands_own(dossier):
    doc, own = dossier["doc"], dossier["own"]
    assert doc["margins"] == own["design"]["margins"]
    for k in ("L", "Lr", "kalman_gain", "linearization", "closed_loop_poles_rad_s"):
        assert doc["design"][k] == own["design"][k], k
    rob = {k: v for k, v in own["robustness"].items()  # (its certificate: certify's, compared below)
           if k not in ("hcsynth_version", "format_version", "requirements", "certificate")}
    assert _untimed(doc["robustness"]) == _untimed(rob)
    cert = {k: v for k, v in own["certify"].items() if k not in ("hcsynth_version", "format_version", "name",
                                                                  "requirements")}
    assert _untimed(doc["certify"]) == _untimed(cert)
    assert doc["verify"]["comparisons"] == own["verify_double"]["comparisons"] + own["verify_float"]["comparisons"]
    assert doc["verify"]["ok"] and all(c["modes_equal"] for c in doc["verify"]["comparisons"])


def _each_requirement_traces_to_its_evidence(dossier):
    doc, own = dossier["doc"], dossier["own"]
    rows = {r["id"]: r for r in doc["requirements"]}
    assert list(rows) == ["SR-1", "SR-2", "SR-3", "SR-4", "SR-5", "SR-6", "R-7", "CLI-1"]
    rob = own["robustness"]
    assert rows["SR-1"]["value"] == rob["p_force_limit"] and rows["SR-1"]["status"] == (
        "pass" if rob["p_force_limit"] <= 0.6 else "fail")
    assert rows["SR-2"]["value"] == own["certify"]["verdict"] == "refuted" and rows["SR-2"]["status"] == "fail"
    pm = own["design"]["margins"]["phase_margin_deg"]
    assert rows["SR-3"]["value"] == pm and rows["SR-3"]["status"] == ("pass" if pm >= 45 else "fail")
    assert rows["SR-4"]["value"] is True and rows["SR-4"]["status"] == "pass"
    assert rows["SR-5"]["value"] is True and doc["misra"]["findings"] == 0 and doc["misra"]["deviations"][0]["id"] == "D1"
    flash = doc["footprint"]["m4"]["flash_bytes"]
    assert rows["SR-6"]["value"] == flash and 100 < flash <= 4096 and rows["SR-6"]["status"] == "pass"
    assert rows["R-7"]["value"] == rob["metrics"]["overshoot_n"]["p95"]
    assert rows["CLI-1"]["require"] == "p_unstable<=1" and rows["CLI-1"]["status"] == "pass"
    assert rows["SR-2"]["text"] == "no instability over the box"
    assert all(r["evidence"] for r in doc["requirements"])
    # a failed requirement: exit 1, the page still written, the failure named
    assert dossier["code"] == 1 and "SR-2" in dossier["err"] and (dossier["out"] / "index.html").exists()
    assert not doc["ok"]


def _names_what_ships(dossier):
    """Identity: the spec's generation SHA-256 is the generated banners'; every generated file of
    every target and precision with the SHA-256 of exactly what generate writes."""
    doc, spec = dossier["doc"], dossier["spec"]
    out = spec.parent / "gen"
    code, _, err = run_cli("generate", spec, "-o", out, "--precision", "float")
    assert code == 0, err
    import hashlib

    files = {f["file"]: f for f in doc["generated_files"] if f["target"] == "c" and f["precision"] == "float"}
    for p in out.iterdir():
        text = p.read_text()
        assert files[p.name]["sha256"] == hashlib.sha256(text.encode()).hexdigest(), p.name
        if p.suffix in (".c", ".h"):
            assert f"sha256 {doc['spec_sha256']}" in text
    assert {(f["target"], f["precision"]) for f in doc["generated_files"]} == {
        (t, p) for t in ("c", "eigen") for p in ("double", "float")}
    assert doc["hcsynth_version"] and doc["spec_file"] == "spec.yaml"
    assert [h["hazard"] for h in doc["hazards"]] == ["excess force on the tissue", "instability of the force loop",
                                                     "contact loss and re-contact impact",
                                                     "sensor faults (NaN, Inf, glitches)"]


@pytest.mark.parametrize("args, field", [
    (("--require", "p_unstable<=>0"), "--require"),
    (("--require", "tea.p95<1"), "--require"),
    (("--samples", "0"), "--samples"),
])
def test_bad_report_input_is_one_line_and_exit_2(args, field, tmp_path):
    code, out, err = run_cli("report", EXAMPLES / "robust-hc-p5.yaml", "-o", tmp_path / "d", *args)
    assert code == 2 and len(err.strip().splitlines()) == 1 and field in err and "Traceback" not in err
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("where", ["a-file", "a-file/d"])
def test_an_output_folder_that_cannot_be_written_is_refused_before_any_work(where, tmp_path):
    (tmp_path / "a-file").write_text("x")
    # the folder is the first thing checked: before the arguments, the spec and any evidence
    code, out, err = run_cli("report", tmp_path / "no-spec.yaml", "-o", tmp_path / where, "--require", "bogus")
    assert code == 2 and ": -o: " in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "a-file").read_text() == "x"


#: what Chromium asks for by itself, whatever the page (its clock, component updates, account
#: check): these do not count as the page's requests (they too end at the sink, never leave)
BROWSER_OWN = (b"GET http://clients2.google.com/time/", b"CONNECT accounts.google.com:443",
               b"CONNECT update.googleapis.com:443", b"POST http://update.googleapis.com/service/update2/")


class _Sink:
    """A proxy on 127.0.0.1 that answers nothing and records the first line of every request made
    to it: the browser is told to send every request there, so nothing leaves the machine and
    every request the page makes is seen (``page_requests``)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.requests = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            conn.settimeout(2)
            try:
                self.requests.append(conn.recv(400).split(b"\r\n")[0])
            except OSError:
                self.requests.append(b"?")
            conn.close()

    @property
    def page_requests(self) -> list:
        return [r for r in self.requests if not r.startswith(BROWSER_OWN)]

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


def _chromium(browser, page, sink, tmp_path, *extra):
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-default-apps",
             f"--proxy-server=http://127.0.0.1:{sink.port}", "--proxy-bypass-list=<-loopback>",
             f"--user-data-dir={tmp_path / 'profile'}"]
    return subprocess.run([browser, *flags, *extra, page.as_uri()], capture_output=True, text=True, timeout=120)


def _renders_in_chromium_with_every_section_and_no_request(dossier, tmp_path):
    tmp_path.mkdir()
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.fail("chromium is missing: .ci/setup installs Debian's chromium")
    control = tmp_path / "control.html"  # the detector itself: a page that loads from a network is seen
    control.write_text('<html><body><img src="http://192.0.2.1/a.png"><link rel="stylesheet" '
                       'href="https://fonts.example.org/x.css"></body></html>')
    sink = _Sink()
    try:
        _chromium(browser, control, sink, tmp_path, "--dump-dom")
    finally:
        sink.close()
    assert len(sink.page_requests) >= 2, sink.requests
    page = dossier["out"] / "index.html"
    sink = _Sink()
    try:
        dom = _chromium(browser, page, sink, tmp_path, "--dump-dom")
        shot, pdf = tmp_path / "page.png", tmp_path / "page.pdf"
        _chromium(browser, page, sink, tmp_path, "--window-size=1200,3000", f"--screenshot={shot}")
        _chromium(browser, page, sink, tmp_path, "--no-pdf-header-footer", f"--print-to-pdf={pdf}")
    finally:
        sink.close()
    assert dom.returncode == 0, dom.stderr[-2000:]
    text = dom.stdout
    for title in ("Identity", "The task", "The design", "Robustness", "The certificate", "Verification",
                  "MISRA C:2012", "Footprint", "Traceability", "Hazards"):
        assert f"<h2>{title}</h2>" in text, title
    assert "SR-2" in text and "refuted" in text and dossier["doc"]["spec_sha256"] in text
    assert text.count("<svg") >= 3  # Bode/Nyquist, the closed loop, the robustness figure: inline
    assert sink.page_requests == [], f"the page asked the network for {sink.page_requests}"
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10000
    printed = pdf.read_bytes()  # it prints: a PDF of several pages
    assert printed[:5] == b"%PDF-" and printed.count(b"/Type /Page") - printed.count(b"/Type /Pages") >= 3
