"""The ROS 2 node on DDS: map-to-goal latency on the Willow 3D map, and memory over time.

    python benchmarks/bench_ros_node.py [--updates N] [--minutes M]

Runs ``vlmnav ros node --map-source voxels`` in its own process on one core (core 0),
offline scorer, and publishes from this process (core 1), over this machine's loopback,
what DYNUS would: the Willow Garage office's occupied and free voxel centres (0.1 m) as a
3D LiDAR has seen them along the first metres of the paper route, and the odometry there.

* **Latency**: for ``--updates`` map updates (the robot at successive places on the
  route, so every update is a new map and a new decision), the time from the occupied
  cloud being written to the node's status for that map arriving with its decision taken
  (``deciding`` false): transport, the clouds to a voxel grid, 3D -> 2D, the navigator and
  the decision. The node publishes ``term_goal`` before that status. Median and 90th
  percentile; target: median under 100 ms.
* **Memory** (``--minutes``, 0 to skip): map updates at 10 Hz for that long; the node's
  resident memory (``VmRSS``) every 10 s, its value after the first minute and at the end.
  Target: no growth beyond the first minute.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import random  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from vlmnav.maps import load_map  # noqa: E402
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN  # noqa: E402
from vlmnav.maps.visibility import observe_3d  # noqa: E402
from vlmnav.ros import messages as m  # noqa: E402
from vlmnav.ros.convert import voxel_centres  # noqa: E402
from vlmnav.ros.dds import QOS_CLOUD, QOS_OUT, QOS_POSE  # noqa: E402
from vlmnav.settings import Settings  # noqa: E402

GOAL = (36.0, 42.0)
ROUTE = [(30.0, 10.0 + 0.5 * i) for i in range(12)]  # the paper route's first 6 m, due north


def beliefs():
    """The robot's 3D map at each place of ROUTE: every scan so far, merged."""
    truth = load_map("willow")
    s = Settings().sensor
    known = np.full(truth.states.shape, UNKNOWN, np.uint8)
    out = []
    for xy in ROUTE:
        seen = observe_3d(truth, (*xy, s.height_m), s.range_m, s.rays, s.rings, s.vertical_fov_deg)
        known = np.where(seen.states != UNKNOWN, seen.states, known)
        grid = type(truth)(known.copy(), truth.resolution, truth.origin)
        out.append((xy, m.point_cloud(voxel_centres(grid, OCCUPIED)), m.point_cloud(voxel_centres(grid, FREE))))
    return out


def rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--updates", type=int, default=60, help="map updates timed (default 60)")
    parser.add_argument("--minutes", type=float, default=10.0, help="minutes of 10 Hz updates for memory (0: skip)")
    args = parser.parse_args()

    domain = random.randrange(100, 230)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cores = os.sched_getaffinity(0)
    node_core, own_core = (0, 1) if {0, 1} <= cores else (min(cores), min(cores))
    # the node's log (a line per decision) goes to a file: an unread pipe would fill and stall it
    node_log = tempfile.TemporaryFile("w+")
    node = subprocess.Popen(
        [sys.executable, "-m", "vlmnav", "ros", "node", "--namespace", "NX01", "--goal", *map(str, GOAL),
         "--map-source", "voxels", "--voxel-size", "0.1"],
        env=env, stdout=subprocess.DEVNULL, stderr=node_log, text=True,
        preexec_fn=lambda: os.sched_setaffinity(0, {node_core}),
    )
    os.sched_setaffinity(0, {own_core})
    print(f"node on core {node_core}, publisher on core {own_core}; building the maps ...", flush=True)
    maps = beliefs()
    dp = DomainParticipant(domain)
    occupied = DataWriter(dp, Topic(dp, "rt/NX01/occupied_grid", m.PointCloud2), QOS_CLOUD)
    free = DataWriter(dp, Topic(dp, "rt/NX01/free_grid", m.PointCloud2), QOS_CLOUD)
    odom = DataWriter(dp, Topic(dp, "rt/NX01/odom", m.Odometry), QOS_POSE)
    status = DataReader(dp, Topic(dp, "rt/NX01/vlmnav/status", m.String), QOS_OUT)
    try:
        while not (occupied.get_matched_subscriptions() and status.get_matched_publications()):
            if node.poll() is not None:
                node_log.seek(0)
                raise RuntimeError(f"the node exited: {node_log.read()}")
            time.sleep(0.05)
        print(f"{len(maps[-1][1].data) // 12:,} occupied and {len(maps[-1][2].data) // 12:,} free voxels "
              f"at the last place", flush=True)

        def update(i: int) -> tuple[float, dict] | None:
            xy, occ, fr = maps[i % len(maps)]
            stamp = float(i + 1)
            odom.write(m.odometry((*xy, 1.5), stamp_s=stamp))
            fr.header.stamp = occ.header.stamp = m.time_of(stamp)
            free.write(fr)
            time.sleep(0.002)
            occupied.write(occ)
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < 10:
                for msg in status.take(N=64):
                    s = json.loads(msg.data)
                    if s["map_stamp_s"] == stamp and not s["deciding"]:
                        return time.perf_counter() - t0, s
                time.sleep(0.0005)
            return None

        update(0)  # the first one pays for imports and caches
        times = []
        for i in range(1, args.updates + 1):
            got = update(i)
            if got is None:
                print(f"update {i}: no answer in 10 s")
                continue
            times.append(got[0])
        ms = sorted(1000 * t for t in times)
        print(f"map update -> decided, term_goal out: median {statistics.median(ms):.1f} ms, "
              f"90th percentile {ms[int(0.9 * (len(ms) - 1))]:.1f} ms, over {len(ms)} updates "
              f"(target: median under 100 ms)", flush=True)

        if args.minutes > 0:
            t_start = time.monotonic()
            samples = []
            cycles = first_cycles = None
            i = args.updates + 1
            next_sample = t_start
            while (now := time.monotonic()) - t_start < 60 * args.minutes:
                xy, occ, fr = maps[i % len(maps)]
                odom.write(m.odometry((*xy, 1.5), stamp_s=float(i)))
                fr.header.stamp = occ.header.stamp = m.time_of(float(i))
                free.write(fr)
                occupied.write(occ)
                for msg in status.take(N=256):
                    cycles = json.loads(msg.data)["cycle"]
                    first_cycles = cycles if first_cycles is None else first_cycles
                i += 1
                if now >= next_sample:
                    samples.append((now - t_start, rss_kb(node.pid)))
                    next_sample += 10
                time.sleep(max(0.0, t_start + (i - args.updates - 1) * 0.1 - time.monotonic()))
            samples.append((time.monotonic() - t_start, rss_kb(node.pid)))
            after_1 = next(kb for t, kb in samples if t >= 60)
            late = [kb for t, kb in samples if t >= 60]
            print(f"memory over {args.minutes:g} min of 10 Hz map updates ({i - args.updates - 1} sent): "
                  f"{samples[0][1] / 1024:.0f} MB at start, {after_1 / 1024:.0f} MB after 1 min, "
                  f"{samples[-1][1] / 1024:.0f} MB at the end; largest after the first minute "
                  f"{max(late) / 1024:.0f} MB ({(max(late) - after_1) / 1024:+.1f} MB)")
            print("RSS every 10 s (MB): " + " ".join(f"{kb / 1024:.0f}" for _, kb in samples))
            sent = i - args.updates - 1
            took = (cycles or 0) - (first_cycles or 0)
            print(f"the node took {took} of the {sent} map updates (it takes the newest when it falls behind)")
    finally:
        node.terminate()  # SIGTERM: the node stops as on Ctrl-C
        code = node.wait(10)
        node_log.seek(0)
        lines = node_log.read().splitlines()
        print(f"node stopped, exit code {code}: {lines[-1] if lines else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
