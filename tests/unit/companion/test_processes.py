"""The demo's and end-to-end tests' child-process helpers."""

import subprocess
import sys

from companion.cli.processes import free_udp_port, stop_process


def test_free_udp_port_is_a_valid_unprivileged_port():
    assert 1024 <= free_udp_port() <= 65535


def test_stop_process_interrupts_then_kills_a_child_that_ignores_sigint():
    polite = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    stop_process(polite)
    assert polite.returncode is not None  # KeyboardInterrupt ended it
    stubborn = subprocess.Popen(
        [sys.executable, "-c",
         "import signal, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
         "print('ready', flush=True); time.sleep(30)"],
        stdout=subprocess.PIPE, text=True,
    )
    assert stubborn.stdout.readline().strip() == "ready"  # its handler is installed
    stop_process(stubborn, grace_s=0.2)
    assert stubborn.returncode == -9  # SIGKILL after the grace period
    stubborn.stdout.close()
    stop_process(stubborn)  # an ended process is left alone
