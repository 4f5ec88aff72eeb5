"""Helpers for the DDS tests: a node in its own process, a publisher process, readers.

Run as a script, this is the publisher process: the Willow Garage map as a 10 m range
sensor sees it from ``--robot``, and odometry there, on ``rt/<ns>/map`` and
``rt/<ns>/odom`` (ROS_DOMAIN_ID from the environment), until killed.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def free_domain() -> int:
    """A DDS domain for one test: tests running side by side do not hear each other."""
    return random.Random(os.getpid() * 7919 + time.time_ns()).randrange(100, 230)


def seen_from(robot, range_m: float = 10.0):
    from vlmnav.maps import load_map
    from vlmnav.maps.visibility import observe_2d

    return observe_2d(load_map("willow-2d"), robot, range_m=range_m)


class NodeProcess:
    """``vlmnav ros node ARGS`` in its own process, its log collected as it runs."""

    def __init__(self, domain: int, *args: str) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
        env.pop("OPENAI_API_KEY", None)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "vlmnav", "ros", "node", *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def log(self) -> str:
        return "\n".join(self.lines)

    def wait_for_line(self, text: str, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in line for line in self.lines):
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"the node exited ({self.proc.returncode}):\n{self.log}")
            time.sleep(0.05)
        raise AssertionError(f"no {text!r} from the node in {timeout} s:\n{self.log}")

    def stop(self, timeout: float = 10.0) -> int:
        """Ctrl-C, and the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError(f"the node did not stop on Ctrl-C within {timeout} s:\n{self.log}") from None
        self._reader.join(5)
        return code


class Publisher:
    """This module as a script in its own process (see the module docstring)."""

    def __init__(self, domain: int, robot=(30.0, 10.0), namespace: str = "NX01") -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__)), "--robot", str(robot[0]), str(robot[1]), "--namespace", namespace],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(10)


def wait_for(reader, timeout: float, predicate=lambda msg: True):
    """The first message ``reader`` takes within ``timeout`` s that satisfies ``predicate``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for msg in reader.take(N=64):
            if predicate(msg):
                return msg
        time.sleep(0.01)
    return None


def _publish(robot, namespace: str) -> None:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    from vlmnav.ros import messages as m
    from vlmnav.ros.dds import QOS_MAP, QOS_POSE, domain_id

    dp = DomainParticipant(domain_id())
    maps = DataWriter(dp, Topic(dp, f"rt/{namespace}/map", m.OccupancyGrid), QOS_MAP)
    odom = DataWriter(dp, Topic(dp, f"rt/{namespace}/odom", m.Odometry), QOS_POSE)
    seen = seen_from(robot)
    t0 = time.time()
    n = 0
    while True:  # a map at 2 Hz, odometry at 10 Hz, as a robot's stack would
        now = time.time() - t0
        odom.write(m.odometry((*robot, 1.0), stamp_s=now))
        if n % 5 == 0:
            maps.write(m.occupancy_grid(seen, stamp_s=now))
        n += 1
        time.sleep(0.1)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--robot", nargs=2, type=float, default=(30.0, 10.0))
    parser.add_argument("--namespace", default="NX01")
    a = parser.parse_args()
    _publish(tuple(a.robot), a.namespace)
