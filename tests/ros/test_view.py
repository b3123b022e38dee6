"""`maglev view` in a real browser: headless Chromium (Debian's chromium and chromium-driver,
driven by selenium; WebGL on SwiftShader) opens the page of `maglev view --up --lockstep`.

- The page shows the 3-D scene and the plots (screenshot 1, the body on its stops); its
  "levitate" button lifts the body off its stops, as the stack's own `pose/truth` shows (from
  the stops, -1.5 mm, to the set-point 0), and the page's z moves with it; its set-point
  control steps z by 100 um, as `pose/truth` shows, and the page's z follows (screenshot 2);
  its fault control sticks Hall sensor z1: the page shows the controller naming it, and
  `pose/truth` shows the body landed; the fault is cleared.
- The view follows the stack `maglev up` records: a stack started in another domain is joined
  (its body, on its stops, shown), and when it stops the page says "no stack".
- The view reads only the display-rate topics, best effort (it holds back no publisher).
- Ctrl-C ends the view and the stack it started.

Both tests share one view, its stack and one browser (each stack start costs seconds). The
screenshots are written to test-output/view/ under the repository root.
"""

import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from maglev_description.machine import DEFAULT
from maglev_ros import cdr, contract, rclpy_adapter

VIEW = [sys.executable, "-m", "maglev_tools.cli", "view"]  # `maglev view`
MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]
REPO = pathlib.Path(__file__).resolve().parents[2]
SHOTS = REPO / "test-output" / "view"
CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
INSTALL = "sudo apt-get install -y chromium chromium-driver   (or: make browser, as root)"
#: The body rests on its stops this far below the nominal pose [m] (the machine's stops).
ON_STOPS_M = -DEFAULT.stops.translation_m
STEP_M = 100e-6
WAIT_S = 60.0  # the longest wait for anything (a cold start of the stack takes ~10 s)
PLOT_REFRESH_S = 1.0  # the plots' next refresh (a few Hz) is on the page after this [s]


def _within(condition, timeout_s=WAIT_S, poll_s=0.1):
    deadline = time.monotonic() + timeout_s
    while True:
        got = condition()
        if got:
            return got
        if time.monotonic() > deadline:
            return got
        time.sleep(poll_s)


# --- processes -------------------------------------------------------------------------------

class Proc:
    """A child process whose output lines are collected by a thread."""

    def __init__(self, argv, env=None):
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, env=env, start_new_session=True)
        self.lines = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def output(self):
        return "\n".join(self.lines)

    def find(self, pattern, timeout_s=WAIT_S):
        """The first match of ``pattern`` in the output (waits; None if none came before the
        process ended or ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while True:
            ended = self.p.poll() is not None
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            if ended or time.monotonic() > deadline:
                return None
            time.sleep(0.1)

    def stop(self, timeout_s=30.0):
        """SIGINT, then the exit code (SIGKILL after ``timeout_s``)."""
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        try:
            return self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.p.pid, signal.SIGKILL)
            self.p.wait()
            raise


def start_view(*args):
    view = Proc(VIEW + ["--port", "0", *args])
    m = view.find(r"maglev view: (http://\S+)")
    assert m, f"the view did not print its URL:\n{view.output()}"
    return view, m.group(1)


class Probe:
    """The stack seen from this process in ``domain``: its true pose (best effort, the newest)."""

    def __init__(self, domain, namespace="/maglev"):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("view_test_probe", context=self.context,
                                      start_parameter_services=False, enable_rosout=False)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.sub = self.node.create_subscription(
            PoseStamped, f"{namespace}/{contract.POSE_TRUTH}", lambda m: None, qos)
        self.ns = namespace
        self.pose = None

    def truth(self):
        """The newest true pose (6 values [m, rad]) that arrived, or the last one known."""
        for msg, _ in rclpy_adapter.take_all(self.sub):
            self.pose = cdr.read_pose(msg)
        return self.pose

    def publishers(self, topic):
        return self.node.count_publishers(f"{self.ns}/{topic}")

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def publishes_display(probe):
    """Whether the stack publishes its display topics (the view's data)."""
    assert _within(lambda: probe.publishers(contract.POSE_TRUTH) > 0), "no stack publishes"
    return _within(lambda: probe.publishers(contract.DISPLAY_PLANT) > 0
                   and probe.publishers(contract.DISPLAY_CONTROLLER) > 0, timeout_s=10.0)


# --- the browser -----------------------------------------------------------------------------

def require_browser():
    """Fail (not skip) with what to install when Debian's chromium or chromium-driver is
    missing."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    if missing:
        pytest.fail(f"{' and '.join(missing)} missing: the browser test needs Debian's chromium "
                    f"and chromium-driver: {INSTALL}", pytrace=False)


def start_browser(profile):
    """Headless Chromium through chromedriver (selenium) with the profile ``profile``."""
    require_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--use-gl=angle", "--window-size=1600,1300",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
                 f"--user-data-dir={profile}"):
        options.add_argument(flag)
    return webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))


class Page:
    """The view's page in the browser, read and operated through its DOM."""

    def __init__(self, driver, url):
        from selenium.webdriver.common.by import By
        self.d, self.By = driver, By
        driver.get(url)

    def _field(self, label):
        """The input (or text area) of the page's field ``label``, or None."""
        found = self.d.find_elements(
            self.By.XPATH, f"//label[normalize-space()='{label}']/ancestor::div[contains("
                           "@class,'mantine-Flex-root')][1]//*[self::input or self::textarea]")
        return found[0] if found else None

    def text(self, label):
        """The value of the page's field ``label`` ('' while it is not there)."""
        try:
            el = self._field(label)
            return el.get_attribute("value") if el is not None else ""
        except Exception:  # noqa: BLE001 -- re-rendered between the find and the read
            return ""

    def wait_text(self, label, pattern, timeout_s=WAIT_S):
        m = _within(lambda: re.search(pattern, self.text(label)), timeout_s)
        assert m, f"the page's {label!r} is {self.text(label)!r}, not {pattern!r}"
        return m

    def z_um(self):
        """The body's z the page shows [um] (None while it shows none)."""
        m = re.search(r"z = (-?\d+\.\d) µm", self.text("body z"))
        return float(m.group(1)) if m else None

    def click(self, text):
        self.d.find_element(self.By.XPATH, f"//button[normalize-space()='{text}']").click()

    def choose(self, label, option):
        """Pick ``option`` in the dropdown ``label`` (a Mantine Select: its input, then the
        option in the list it opens)."""
        self._field(label).click()
        self.d.find_element(self.By.XPATH, f"//*[@role='option' and normalize-space()='{option}']"
                            ).click()
        assert _within(lambda: self.text(label) == option, 10.0), self.text(label)

    def type(self, label, text):
        from selenium.webdriver.common.keys import Keys
        el = self._field(label)
        el.send_keys(Keys.CONTROL, "a")
        el.send_keys(text)

    def dismiss_notifications(self):
        """Close the page's notifications (WebGL in software is said over the scene)."""
        for button in self.d.find_elements(self.By.CSS_SELECTOR,
                                           ".mantine-Notification-root button"):
            try:
                button.click()
            except Exception:  # noqa: BLE001 -- gone meanwhile
                pass

    def screenshot(self, name):
        """The page as ``test-output/view/<name>`` (printed); the number of distinct colours
        in the 3-D canvas's part of it (one: blank; thousands: shaded solids)."""
        import io

        from PIL import Image
        SHOTS.mkdir(parents=True, exist_ok=True)
        path = SHOTS / name
        png = self.d.get_screenshot_as_png()
        path.write_bytes(png)
        print(f"test_view: screenshot {path}")
        x, y, w, h = self.d.execute_script(  # the largest canvas: three.js's (uPlot has others)
            "const c = [...document.querySelectorAll('canvas')].map(e => e.getBoundingClientRect())"
            ".sort((a, b) => b.width * b.height - a.width * a.height)[0];"
            "return c ? [c.x, c.y, c.width, c.height] : [0, 0, 0, 0];")
        scale = self.d.execute_script("return window.devicePixelRatio") or 1
        box = tuple(int(round(v * scale)) for v in (x, y, x + w, y + h))
        region = Image.open(io.BytesIO(png)).convert("RGB").crop(box)
        return len(region.getcolors(maxcolors=max(1, region.width * region.height)) or ())


def _z_of(probe):
    pose = probe.truth()
    return None if pose is None else pose[2]


@pytest.fixture(scope="module")
def viewed(tmp_path_factory):
    """(view, page, probe, domain): `maglev view --up --lockstep` and its page in the browser,
    the stack seen from here. Afterwards: Ctrl-C to the view; ``viewed.stopped`` holds its
    exit code, its output and whether the stack it started stopped publishing."""
    require_browser()  # before anything starts
    domain = int(os.environ["ROS_DOMAIN_ID"])
    log_dir = tmp_path_factory.mktemp("view_stack")
    view, url = start_view("--up", "--lockstep", "--log-dir", str(log_dir))
    probe = Probe(domain)
    profile = tempfile.mkdtemp(prefix="maglev-view-chromium-")
    driver = None
    try:
        assert view.find(r"maglev view: /maglev · ROS_DOMAIN_ID %d" % domain), \
            f"the view joined no stack:\n{view.output()}"
        assert publishes_display(probe), "the stack publishes no display topics"
        driver = start_browser(profile)
        yield view, Page(driver, url), probe, domain
    finally:
        if driver is not None:
            driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
        code = view.stop()
        gone = _within(lambda: probe.publishers(contract.POSE_TRUTH) == 0, timeout_s=20.0)
        probe.close()
    assert code == 0, view.output()
    assert "Traceback" not in view.output(), view.output()
    assert gone, "the stack the view started still publishes after Ctrl-C to the view"


# --- the tests -------------------------------------------------------------------------------

def test_the_page_levitates_steps_z_and_injects_a_sensor_fault(viewed):
    view, page, probe, _ = viewed
    page.wait_text("stack", r"plant time")
    page.wait_text("body z", r"z = -?\d")
    # the stack (not the page) says the body rests on its stops; the page shows it there
    assert _within(lambda: _z_of(probe) is not None)
    assert abs(_z_of(probe) - ON_STOPS_M) < 0.1e-3, _z_of(probe)
    z_before = page.z_um()
    assert abs(z_before - ON_STOPS_M * 1e6) < 100, z_before
    page.dismiss_notifications()
    time.sleep(PLOT_REFRESH_S)
    assert page.screenshot("1_on_the_stops.png") > 200, "the 3-D canvas is blank: no WebGL?"

    page.click("levitate")
    page.wait_text("reply", r"levitate: accepted")
    # lifted off: from the stops to the set-point (0) within 20 um, as the stack says
    assert _within(lambda: (z := _z_of(probe)) is not None and abs(z) < 20e-6), \
        f"z = {_z_of(probe)} m after levitate"
    assert _within(lambda: (z := page.z_um()) is not None and abs(z) < 20), \
        f"the page shows {page.text('body z')!r} after lift-off"
    assert page.z_um() - z_before > 0.9 * -ON_STOPS_M * 1e6

    page.choose("axis", "z")
    page.type("value", "100um")
    page.click("step")
    page.wait_text("reply", r"set-point z = 100 µm: accepted")
    assert _within(lambda: abs(_z_of(probe) - STEP_M) < 10e-6), \
        f"z = {_z_of(probe)} m after the step of {STEP_M} m"
    assert _within(lambda: (z := page.z_um()) is not None and abs(z - STEP_M * 1e6) < 10), \
        f"the page shows {page.text('body z')!r} after the step"
    time.sleep(PLOT_REFRESH_S)
    assert page.screenshot("2_after_z_step.png") > 200, "the 3-D canvas is blank"

    # a Hall sensor stuck, from the page: the controller names it and lands the body
    page.choose("sensor", "z1")
    page.choose("fault", "stuck")
    page.click("inject")
    page.wait_text("reply", r"fault.hall.z1 = stuck: accepted")
    page.wait_text("mode", r"faulty sensors: z1")
    assert _within(lambda: abs(_z_of(probe) - ON_STOPS_M) < 0.1e-3), \
        f"z = {_z_of(probe)} m after a z sensor failed (landed: {ON_STOPS_M} m)"
    page.click("clear")
    page.wait_text("reply", r"fault.hall.z1 = none: accepted")


def test_the_view_reads_only_the_display_rate_topics_and_best_effort(viewed):
    """No publisher of the stack waits for the view: it reads the ~30 Hz display topics, the
    diagnostics and the coil-fault reports, every one best effort (as the stack's graph shows
    its subscriptions)."""
    view, _, probe, _ = viewed
    name, ns = f"maglev_view_{view.p.pid}", "/maglev"
    want = {f"{ns}/{contract.DISPLAY_PLANT}", f"{ns}/{contract.DISPLAY_CONTROLLER}",
            contract.DIAGNOSTICS, f"{ns}/{contract.COIL_FAULTS}"}

    def topics():
        try:
            return {t for t, _ in probe.node.get_subscriber_names_and_types_by_node(name, ns)}
        except Exception:  # noqa: BLE001 -- the node not discovered yet
            return set()
    assert _within(lambda: topics() == want, 20.0), topics()
    for topic in want:
        mine = [i for i in probe.node.get_subscriptions_info_by_topic(topic)
                if i.node_name == name]
        assert mine and all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                            for i in mine), (topic, mine)


def test_the_page_follows_the_recorded_stack_and_says_when_there_is_none(viewed, tmp_path):
    view, page, probe, domain = viewed
    other = (domain + 50) % 100 + 1  # another domain: the view must follow the record there
    stack = Proc(MAGLEV + ["up", "--lockstep", "--log-dir", str(tmp_path)],
                 env={**os.environ, "ROS_DOMAIN_ID": str(other)})
    try:
        assert stack.find(r"driver active"), stack.output()
        try:
            page.wait_text("stack", r"^/maglev · ROS_DOMAIN_ID %d · maglev up pid %d · plant "
                           "time" % (other, stack.p.pid))
        except AssertionError as err:  # what the view and the new stack said, to find why
            logs = {p.name: p.read_text(errors="replace")[-1500:]
                    for p in sorted(tmp_path.glob("*.log"))}
            raise AssertionError(f"{err}\nview: {view.output()[-2000:]}\nstack: "
                                 f"{stack.output()[-1500:]}\nlogs: {logs}") from None
        # the new stack's body, on its stops
        assert _within(lambda: (z := page.z_um()) is not None
                       and abs(z - ON_STOPS_M * 1e6) < 100), page.text("body z")
    finally:
        code = stack.stop()
    assert code == 0, stack.output()
    page.wait_text("stack", r"^no stack")
