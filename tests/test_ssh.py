"""A study over real SSH: the deployment guide's recipe (docs/guide/deployment.md) (its `Match User`
block and its ForceCommand wrapper) in a real sshd on 127.0.0.1, driven through a real terminal
(tmux).

The test makes a host key and a client key, starts `sshd -D` as its own child process on a
free high port, checks what the study account can and cannot do (no shell command, no
forwarding, nothing but a participant code), checks that a code opens only its own
participant's session while another code, a revoked one or a bare id get the same answer,
then runs a session in tmux through `ssh -tt`: the participant's code typed at the prompt,
consent, a valid practice demonstration, a study demonstration started; then it cuts the link
(SIGKILL to the ssh client). The server-side app dies of the hangup; its log must pass
`lfdtui log check`, and the same code over a new connection must resume and complete the
session, which then replays exactly (`lfdtui replay --headless --verify`).

Needs root (sshd), openssh-server, openssh-client and tmux: skipped without them, except in
CI (LFDTUI_CI set), where .ci/run installs them and a missing one fails the test.
"""

from __future__ import annotations

import os
import pwd
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import Tmux
from lfdtui.store.log_reader import find_sessions, read_log

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

IN_CI = bool(os.environ.get("LFDTUI_CI"))
SSHD = "/usr/sbin/sshd"
REPO = Path(__file__).resolve().parents[1]
PID = "SSH1"
LIFETIME = 120  # seconds: sshd and each ssh client stop by themselves after this
TIMEOUT = shutil.which("timeout")


def bounded(argv: list[str], *options: str) -> list[str]:
    """`argv` under coreutils' timeout (LIFETIME seconds), when it is there."""
    return [TIMEOUT, *options, "-k", "5", str(LIFETIME), *argv] if TIMEOUT else argv


# The guide's recipe, verbatim: the Match block (the user name and the wrapper's path filled
# in) and the ForceCommand wrapper (its paths and condition set by `wrapper_for`).
MATCH_BLOCK = """\
# At the end of /etc/ssh/sshd_config; then: sshd -t && systemctl reload ssh
Match User {user}
    ForceCommand {wrapper}
    PermitTTY yes
    DisableForwarding yes
    AllowTcpForwarding no
    AllowAgentForwarding no
    X11Forwarding no
    PermitTunnel no
    PermitUserRC no
    PasswordAuthentication no
"""
WRAPPER = """\
#!/bin/sh
L=/opt/lfdtui/venv/bin/lfdtui S=/srv/lfdtui/sessions T=/srv/lfdtui/study.toml
umask 077
[ -t 0 ] || { echo "The study needs a terminal: connect with ssh -t" >&2; exit 1; }
case "$SSH_ORIGINAL_COMMAND" in
  "") exec "$L" join --sessions "$S" --study "$T" --condition auto ;;
  *) echo "This account only runs the study." >&2; exit 1 ;;
esac
"""


def wrapper_for(lfdtui: Path, sessions: Path, study: Path, condition: str) -> str:
    """The guide's wrapper with this test's paths and condition."""
    text = WRAPPER
    for old, new in (
        ("/opt/lfdtui/venv/bin/lfdtui", lfdtui),
        ("/srv/lfdtui/sessions", sessions),
        ("/srv/lfdtui/study.toml", study),
        ("--condition auto", f"--condition {condition}"),
    ):
        assert text.count(old) == 1, old
        text = text.replace(old, str(new))
    return text


LAUNCHER = """\
#!/bin/sh
# lfdtui from this checkout, with the Python running the tests.
PYTHONPATH={repo}${{PYTHONPATH:+:$PYTHONPATH}}
export PYTHONPATH
exec {python} -m lfdtui "$@"
"""
STUDY = """\
[study]
name = "ssh"
animation = "none"
assignment = "alternation"
[world]
map = "world.txt"
slip = 0.0
[practice]
map = "practice.txt"
[demonstrations]
per_set = 1
[protocol]
max_sets = 2
min_sets = 2
allow_continue_after_max = false
explanations_shown = 1
action_predictions = 1
goal_predictions = 1
[texts]
explanatory_statement = "A study over SSH. Researcher: Test Person, test@example.org."
debrief = "Thank you! To withdraw your data, write to test@example.org."
instructions = ["The only page of instructions."]
"""


def need(path: str | None, name: str, package: str) -> str:
    if path is None or not os.path.exists(path):
        message = f"{name} is not installed (apt-get install {package})"
        if IN_CI:
            pytest.fail(message + "; CI must install it")
        pytest.skip(message)
    return path


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def app_pids(sessions: Path) -> list[int]:
    """Pids of lfdtui processes whose command line names our (unique) sessions folder."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if str(sessions).encode() in argv and b"lfdtui" in argv and b"-m" in argv:
                pids.append(int(entry.name))
    return pids


def wait_until(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


class Rig:
    """sshd with the recipe, the keys, and the command line of a client."""

    def __init__(self, tmp: Path, port: int, user: str, sessions: Path):
        self.tmp, self.port, self.user, self.sessions = tmp, port, user, sessions
        self.key = tmp / "client_key"

    def ssh(self, *extra: str) -> list[str]:
        return [
            shutil.which("ssh"),
            "-F",
            "/dev/null",
            "-p",
            str(self.port),
            "-i",
            str(self.key),
            "-o",
            "IdentitiesOnly=yes",
            "-o",
            "BatchMode=yes",
            "-o",
            "ConnectTimeout=10",
            "-o",
            "StrictHostKeyChecking=no",
            "-o",
            "UserKnownHostsFile=/dev/null",
            "-o",
            "LogLevel=ERROR",
            *extra,
            f"{self.user}@127.0.0.1",
        ]


@pytest.fixture
def rig(tmp_path):
    need(shutil.which("ssh"), "ssh", "openssh-client")
    need(SSHD, "sshd", "openssh-server")
    keygen = need(shutil.which("ssh-keygen"), "ssh-keygen", "openssh-client")
    if os.geteuid() != 0:
        if IN_CI:
            pytest.fail("the SSH test runs sshd, which needs root; CI runs as root")
        pytest.skip("sshd needs root")
    Path("/run/sshd").mkdir(parents=True, exist_ok=True)  # sshd's privilege separation dir
    user = pwd.getpwuid(os.geteuid()).pw_name
    for name in ("host_key", "client_key"):
        subprocess.run(
            [
                keygen,
                "-q",
                "-t",
                "ed25519",
                "-N",
                "",
                "-C",
                "lfdtui-test",
                "-f",
                str(tmp_path / name),
            ],
            check=True,
            timeout=30,
        )
    authorized = tmp_path / "authorized_keys"
    authorized.write_text((tmp_path / "client_key.pub").read_text())
    (tmp_path / "world.txt").write_text("P.N\n")
    (tmp_path / "practice.txt").write_text(".P\n")
    (tmp_path / "study.toml").write_text(STUDY)
    sessions = tmp_path / "sessions"
    launcher = tmp_path / "lfdtui"
    launcher.write_text(LAUNCHER.format(repo=REPO, python=sys.executable))
    wrapper = tmp_path / "lfdtui-study"
    wrapper.write_text(
        wrapper_for(
            lfdtui=launcher, sessions=sessions, study=tmp_path / "study.toml", condition="ef"
        )
    )
    for script in (launcher, wrapper):
        script.chmod(0o755)
    port = free_port()
    config = tmp_path / "sshd_config"
    config.write_text(
        f"""\
Port {port}
ListenAddress 127.0.0.1
HostKey {tmp_path / "host_key"}
PidFile {tmp_path / "sshd.pid"}
AuthorizedKeysFile {authorized}
UsePAM no
StrictModes no
PermitRootLogin prohibit-password
KbdInteractiveAuthentication no
Subsystem sftp /usr/lib/openssh/sftp-server
LogLevel VERBOSE
"""
        + MATCH_BLOCK.format(user=user, wrapper=wrapper)
    )
    check = subprocess.run(
        [SSHD, "-t", "-f", str(config)], capture_output=True, text=True, timeout=30
    )
    assert check.returncode == 0, check.stderr
    effective = subprocess.run(
        [SSHD, "-T", "-f", str(config), "-C", f"user={user},host=localhost,addr=127.0.0.1"],
        capture_output=True,
        text=True,
        timeout=30,
    ).stdout.splitlines()
    for line in (
        f"forcecommand {wrapper}",
        "permittty yes",
        "disableforwarding yes",
        "allowtcpforwarding no",
        "x11forwarding no",
        "permittunnel no",
        "allowagentforwarding no",
        "permituserrc no",
        "passwordauthentication no",
    ):
        assert line in effective, line
    log = tmp_path / "sshd.log"
    with open(log, "wb") as out:
        sshd = subprocess.Popen(
            bounded([SSHD, "-D", "-e", "-f", str(config)]),
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 20
        while True:
            assert sshd.poll() is None, f"sshd exited:\n{log.read_text()}"
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                assert time.monotonic() < deadline, f"sshd did not listen:\n{log.read_text()}"
                time.sleep(0.1)
        yield Rig(tmp_path, port, user, sessions)
    finally:
        try:
            os.killpg(sshd.pid, signal.SIGTERM)  # the listener (its group: timeout, sshd)
        except ProcessLookupError:
            pass
        try:
            sshd.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(sshd.pid, signal.SIGKILL)
            sshd.wait(5)
        for pid in app_pids(sessions):  # an app left behind by a failed test
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_the_documented_recipe_is_the_tested_one():
    readme = (REPO / "docs" / "guide" / "deployment.md").read_text(encoding="utf-8")
    if "Match User lfdstudy" not in readme:
        pytest.fail("docs/guide/deployment.md has no SSH recipe")

    def indented(text: str) -> str:
        return "".join(f"    {line}\n" if line else "\n" for line in text.splitlines())

    assert indented(WRAPPER) in readme
    assert (
        indented(MATCH_BLOCK.format(user="lfdstudy", wrapper="/usr/local/bin/lfdtui-study"))
        in readme
    )


def test_the_study_account_gets_the_study_and_nothing_else(rig):
    def ssh(*args: str) -> tuple[int, str]:
        out = subprocess.run(
            rig.ssh(*args[:-1]) + list(args[-1:]),
            capture_output=True,
            text=True,
            timeout=30,
            stdin=subprocess.DEVNULL,
        )
        return out.returncode, out.stdout + out.stderr

    code, output = ssh("-tt", "cat /etc/passwd")  # any other command: refused
    assert code == 1 and "This account only runs the study." in output
    assert "root:" not in output
    code, output = ssh("-T", "")  # no terminal: told to use ssh -t
    assert code == 1 and "connect with ssh -t" in output
    code, output = ssh("-T", "-s", "sftp")  # no file transfer
    assert code == 1 and "root:" not in output
    code, output = ssh("-W", f"127.0.0.1:{rig.port}", "")  # no forwarding (here: to sshd)
    assert code == 255 and "stdio forwarding failed" in output and "SSH-2.0" not in output
    for bad in ("resume P01", "join --participant P01", "run --participant P01"):
        code, output = ssh("-tt", bad)  # only the code prompt, no command
        assert code == 1 and "This account only runs the study." in output, output
    assert not rig.sessions.exists() or not any(rig.sessions.iterdir())


def test_a_code_opens_only_its_own_session(rig):
    from lfdtui.store.links import LinkStore, display_code
    from lfdtui.store.session import Session
    from lfdtui.study.config import load_study

    store = LinkStore(rig.sessions)
    codes = {pid: display_code(token) for pid, token in store.create(3, prefix="S")}
    store.revoke("S03")
    config = load_study(rig.tmp / "study.toml")
    Session.start(config, rig.sessions, "S01", "ef", header_extra={"entry": "link"}).close()
    Session.start(config, rig.sessions, "LAB1", "ef").close()  # a lab session, no link

    def typed(text: str) -> tuple[int, str]:
        out = subprocess.run(
            rig.ssh("-tt"), input=(text + "\n") * 3, capture_output=True, text=True, timeout=60
        )  # three tries, then out
        return out.returncode, (out.stdout + out.stderr).replace(text, "<typed>")

    answers = {
        what: typed(text)
        for what, text in {
            "an id with a session": "S01",
            "an id without one": "S02",
            "a lab id": "LAB1",
            "a made-up code": "abcd-efgh-jkmn-pqrs-tvwx-yz01-23",
            "a revoked code": codes["S03"],
            "a path": "../../etc/passwd",
        }.items()
    }
    assert len(set(answers.values())) == 1, answers  # one answer, whatever was typed
    code, output = answers["an id with a session"]
    assert code == 1 and "That code or link does not open a study session" in output
    for secret in (str(rig.sessions), str(rig.tmp), "S01", "S02", "LAB1", "Traceback", "error"):
        assert secret not in output, (secret, output)
    before = {p.name: p.read_bytes() for p in rig.sessions.glob("*.jsonl")}

    tmux = Tmux(need(shutil.which("tmux"), "tmux", "tmux"), f"lfdtui-code-{os.getpid()}")
    try:
        for pid, expect in (("S02", "Explanatory statement"), ("S01", "Explanatory statement")):
            tmux("kill-server")
            tmux.start("exec " + shlex.join(bounded(rig.ssh("-tt"), "--foreground")))
            tmux.wait_for("participant code")
            tmux("send-keys", "-t", "study", "-l", codes[pid].upper())
            tmux.keys("Enter")
            screen = tmux.wait_for(expect)
            assert f"participant {pid}" in screen
            tmux.keys("C-e", "C-q")  # no experimenter secret: no menu;
            screen = tmux.wait_for("Quit?")  # the keys are taken in order, so
            assert "pause" not in screen.lower()  # ctrl+e had its effect by now
            assert "lfdtui resume" not in screen  # no command for a participant
            tmux.keys("y")
            wait_until(lambda: not app_pids(rig.sessions), 20, "the app to exit")
    finally:
        tmux("kill-server")
    s01 = read_log(find_sessions(rig.sessions, "S01")[0])
    assert [e["type"] for e in s01.events].count("resumed") == 1  # its own session, resumed
    [s02] = find_sessions(rig.sessions, "S02")
    assert read_log(s02).header["entry"] == "link"
    lab = find_sessions(rig.sessions, "LAB1")[0]
    assert lab.read_bytes() == before[lab.name]  # nobody else's touched


def test_session_over_ssh_survives_a_cut_link_and_resumes(rig):
    tmux = Tmux(need(shutil.which("tmux"), "tmux", "tmux"), f"lfdtui-ssh-{os.getpid()}")

    def connect(*command: str) -> None:
        client = shlex.join(bounded(rig.ssh("-tt") + list(command), "--foreground"))
        tmux("kill-server")
        tmux.start("exec " + client)

    from lfdtui.store.links import LinkStore, display_code

    [(pid, token)] = LinkStore(rig.sessions).create(1, prefix=PID)

    def enter_code() -> None:
        tmux.wait_for("participant code")
        tmux("send-keys", "-t", "study", "-l", display_code(token))
        tmux.keys("Enter")

    try:
        connect()  # a new session: the code is asked first
        enter_code()
        tmux.wait_for("Explanatory statement")
        tmux.keys("Enter")
        tmux.consent_to_practice()
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter")
        tmux.wait_for("Moves used: 0 /")
        tmux.keys("Right")  # the practice goal: a valid demonstration
        tmux.wait_for("PRACTICE FEEDBACK")
        tmux.keys("Enter")
        tmux.wait_for("Demonstration 1 of 1")
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter")
        tmux.wait_for("Moves used: 0 /")  # a study demonstration under way

        apps = app_pids(rig.sessions)
        assert len(apps) == 1, apps
        client = tmux.pane_pid()
        if TIMEOUT:  # the pane runs timeout, which runs ssh
            children = Path(f"/proc/{client}/task/{client}/children").read_text().split()
            assert len(children) == 1, children
            client = int(children[0])
        assert Path(f"/proc/{client}/comm").read_text().strip() == "ssh"
        os.kill(client, signal.SIGKILL)  # the link is cut
        wait_until(
            lambda: (
                not Path(f"/proc/{apps[0]}").exists()
                or Path(f"/proc/{apps[0]}/stat").read_text().split()[2] == "Z"
            ),
            15,
            "the server-side app to die of the hangup",
        )

        [path] = find_sessions(rig.sessions, pid)
        assert (path.stat().st_mode & 0o777) == 0o600
        assert (rig.sessions.stat().st_mode & 0o777) == 0o700
        cut = read_log(path)
        kinds = [e["type"] for e in cut.events]
        assert "end" not in kinds and kinds[-1] == "choose_start"
        assert [e for e in cut.events if e["type"] == "consent"][0]["agree"] is True
        assert [e["valid"] for e in cut.events if e["type"] == "demo_end"] == [True]
        check = subprocess.run(
            [sys.executable, "-m", "lfdtui", "log", "check", str(path)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert check.returncode == 0, check.stdout + check.stderr
        assert "ended: no (resumable)" in check.stdout

        connect()  # a new connection: the same code resumes
        enter_code()
        tmux.wait_for("Demonstration 1 of 1")
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter")
        tmux.wait_for("Moves used: 0 /")
        tmux.keys("Left")  # the preferred goal: the set is complete
        tmux.wait_for("Robot performance")
        tmux.keys("Enter")
        tmux.wait_for("What the robot learnt")
        tmux.keys("Enter")
        tmux.wait_for("Action prediction")
        tmux.keys("Left", "2")
        tmux.wait_for("Goal prediction")
        tmux.keys("p", "1")
        tmux.wait_for("Choose a start cell")  # set 2 of min_sets = 2
        tmux.keys("Enter")
        tmux.wait_for("Moves used: 0 /")
        tmux.keys("Left")
        tmux.wait_for("Robot performance")
        tmux.keys("Enter")
        tmux.wait_for("What the robot learnt")
        tmux.keys("Enter")
        tmux.wait_for("Action prediction")  # the final predictions
        tmux.keys("Up", "1")
        tmux.wait_for("Goal prediction")
        tmux.keys("p", "6")
        tmux.wait_for("Questionnaire")
        tmux.keys("5", "7", "4", "5", "Enter")
        tmux.wait_for("Thank you")
        tmux.keys("Enter")
        tmux.wait_for("The session is complete")
        tmux.keys("Enter")
        wait_until(lambda: not app_pids(rig.sessions), 15, "the resumed app to exit")
    finally:
        tmux("kill-server")

    log = read_log(path)
    kinds = [e["type"] for e in log.events]
    assert kinds.count("resumed") == 1 and "interrupt_demo" in kinds
    assert log.events[-1]["type"] == "end" and log.events[-1]["how"] == "completed"
    study = [e for e in log.events if e["type"] == "demo_end" and not e.get("practice")]
    assert [e["valid"] for e in study if e["valid"]] == [True, True]  # one per set
    check = subprocess.run(
        [sys.executable, "-m", "lfdtui", "log", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert check.returncode == 0 and "ended: completed" in check.stdout, check.stdout
    replay = subprocess.run(
        [sys.executable, "-m", "lfdtui", "replay", str(path), "--headless", "--verify"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert replay.returncode == 0, replay.stdout + replay.stderr
