#!/usr/bin/env python3
"""A fake ROS 2 robot fleet that is neither Rust nor ours: Eclipse Cyclone
DDS from PyPI (`cyclonedds`), speaking ROS 2's topic names, type names and
service mapping with no ROS installation. A kinematic model of the robots
a site file names (holonomic bases, two hands each), which:

* publishes per robot `<ns>/odom` (nav_msgs/Odometry in `<ns>/odom`, the
  REP 105 frame whose origin is the robot's start), `/tf` (`map ->
  <ns>/odom`), `<ns>/detections` (vision_msgs/Detection3DArray in
  `<ns>/base_link`: every movable object in range in the robot's room);
* obeys `<ns>/cmd_vel` (geometry_msgs/Twist in the body frame; a driver
  stops by itself when cmd_vel goes quiet for 0.5 s);
* serves `<ns>/navigate_to_pose` as Nav2 does (nav2_msgs/action/NavigateToPose,
  a goal pose in `map`; a new goal pre-empts the one under way, a cancel
  stops the robot where it is; while a goal runs and no moving cmd_vel comes,
  the base drives there itself);
* serves `<ns>/skill` (elhplan_msgs/action/Skill: grasp, put on, put in,
  open) over rmw_cyclonedds' request/reply mapping, and its cancel service
  (action_msgs/srv/CancelGoal): a cancelled skill is not carried out and its
  result says CANCELED with the hands as they are;
* publishes its own ground truth on `/elhplan/truth` (it knows where its
  objects are; a real fleet would not).

    fake_fleet.py SITE.json [--domain N] [--speedup F] [--fault KIND:ROBOT@SECONDS ...] [--log-cmd]
                  [--skill-s S]

--skill-s: simulated seconds a skill takes (default 0.5); with --log-cmd
each accepted goal and each cancel is printed (FLEET goal / FLEET cancel; for
navigation FLEET nav / FLEET navcancel).

Faults (for the provider's bad-input tests): nan (odometry NaN for 1 s),
jump (the pose reported 10 m off for 0.25 s: a glitch, shorter than the
provider's 20-pose settle, so it is held and never taken as a re-localisation), slow (odometry at 1 Hz for 3 s),
pause (nothing published for 5 s), die (the process exits); durations in
wall seconds. SECONDS are simulated seconds from the first moving cmd_vel.
"""

import argparse
import json
import math
import os
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros2_types as m

FRAME_DT = 0.1  # simulated seconds per frame (the HAL's)
SPEED = 0.5  # m/s, as shared_types::physical::ROBOT_SPEED_MPS
REACH = 1.2  # m, as REACH_M
SENSOR_RANGE = 8.0  # m, as SENSOR_RANGE_M
SKILL_S = 0.5  # simulated seconds a skill takes (--skill-s)
CMD_TIMEOUT_S = 0.5  # the driver's own cmd_vel watchdog, wall seconds
CONTAINERS = {"fridge", "kitchencabinet", "bathroomcabinet", "cabinet", "stove", "dishwasher", "microwave"}
# SkillKind / SkillResult tags (WIRE.md)
GRASP, PUT_ON, PUT_IN, PUT_INTO_HELD, OPEN = 1, 2, 3, 4, 5
OK, OUT_OF_REACH, HANDS_FULL, NOT_HELD, CLOSED, FULL, HELD_BY_OTHER, UNKNOWN, WRONG, INVALID = range(1, 11)

# ROS 2's QoS as drivers use it; XCDR1 (what rmw_cyclonedds writes).
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), XCDR1)
RELIABLE = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10), XCDR1)


def stamp(now):
    return m.Time(sec=int(now), nanosec=int((now % 1.0) * 1e9))


def quat(yaw):
    return m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def inside(rect, x, y, margin=0.0):
    return rect[0] - margin <= x <= rect[2] + margin and rect[1] - margin <= y <= rect[3] + margin


class Fleet:
    def __init__(self, site, dp, speedup, faults):
        self.site = site
        self.speedup = speedup
        self.faults = faults
        self.sim_t = 0.0
        self.rooms = [r["rects"][0] for r in site["rooms"]]
        self.furniture = {f["name"]: f for f in site["furniture"]}
        self.open = set()
        self.objects = {}
        for o in site["objects"]:
            z = self.furniture[o["on"]]["top_z"] if o.get("on") else 0.04
            self.objects[o["name"]] = {"cls": o["class"], "pos": [o["x"], o["y"], z], "held_by": None,
                                       "on": o.get("on"), "inside": None}
        self.robots = []
        for i, r in enumerate(site["robots"]):
            ns = r["namespace"].strip("/")
            rb = {"ns": ns, "start": (r["x"], r["y"], r.get("yaw", 0.0)), "x": r["x"], "y": r["y"],
                  "yaw": r.get("yaw", 0.0), "cmd": (0.0, 0.0, 0.0), "cmd_at": 0.0, "hands": [None, None],
                  "goals": {}, "waiting": [], "last_odom": -1e9, "distance": 0.0,
                  "nav": None, "nav_goals": {}, "nav_waiting": []}

            def topic(name, typ):
                return Topic(dp, name, typ)

            rb["odom"] = DataWriter(dp, topic(f"rt/{ns}/odom", m.Odometry), qos=SENSOR)
            rb["det"] = DataWriter(dp, topic(f"rt/{ns}/detections", m.Detection3DArray), qos=SENSOR)
            rb["cmd_vel"] = DataReader(dp, topic(f"rt/{ns}/cmd_vel", m.Twist), qos=RELIABLE)
            # each action's services over rmw_cyclonedds' request/reply mapping
            actions = [("", "skill", m.SendGoalRequest, m.SendGoalResponse, m.GetResultRequest, m.GetResultResponse),
                       ("nav_", "navigate_to_pose", m.NavSendGoalRequest, m.NavSendGoalResponse,
                        m.NavGetResultRequest, m.NavGetResultResponse)]
            for key, action, goal_rq, goal_rr, res_rq, res_rr in actions:
                base = f"{ns}/{action}/_action"
                for name, svc, rq, rr in [("goal", "send_goal", goal_rq, goal_rr), ("res", "get_result", res_rq, res_rr),
                                          ("cancel", "cancel_goal", m.CancelGoalRequest, m.CancelGoalResponse)]:
                    rb[f"{key}{name}_rq"] = DataReader(dp, topic(f"rq/{base}/{svc}Request", rq), qos=RELIABLE)
                    rb[f"{key}{name}_rr"] = DataWriter(dp, topic(f"rr/{base}/{svc}Reply", rr), qos=RELIABLE)
            self.robots.append(rb)
        self.tf = DataWriter(dp, Topic(dp, "rt/tf", m.TFMessage), qos=RELIABLE)
        self.truth = DataWriter(dp, Topic(dp, "rt/elhplan/truth", m.EpisodeTruth), qos=RELIABLE)
        self.counts = {"cmd_vel": 0, "cmd_vel_moving": 0, "goals": 0, "results": 0, "cancelled": 0,
                       "nav_goals": 0, "nav_cancelled": 0, "nav_reached": 0}
        self.skill_s = SKILL_S
        self.log_cmd = False
        self.first_cmd = None

    def since_driven(self):
        """Simulated seconds since the first moving cmd_vel or navigation goal (None before): fault
        times count from there, so they fall while the robots work however
        long the planner side took to start."""
        return None if self.first_cmd is None else self.sim_t - self.first_cmd

    def fault(self, kind, r):
        t = self.since_driven()
        if t is None:
            return False
        for (k, robot, at) in self.faults:
            dur = {"nan": 1.0, "jump": 0.25, "slow": 3.0, "pause": 5.0, "die": 1e9}[k]
            if k == kind and robot == r and at <= t < at + dur * self.speedup:
                return True
        return False

    def room_of(self, x, y):
        for i, rc in enumerate(self.rooms):
            if inside(rc, x, y):
                return i
        return None

    def reach_furniture(self, rb, f):
        fp = f["footprint"]
        dx = max(fp[0] - rb["x"], rb["x"] - fp[2], 0.0)
        dy = max(fp[1] - rb["y"], rb["y"] - fp[3], 0.0)
        return math.hypot(dx, dy)

    def skill(self, i, goal):
        rb = self.robots[i]
        hands = rb["hands"]
        target = goal.target
        if goal.kind == GRASP:
            o = self.objects.get(target)
            if o is None:
                return WRONG if target in self.furniture else UNKNOWN
            if o["held_by"] == i:
                return OK
            if o["held_by"] is not None:
                return HELD_BY_OTHER
            if o["inside"] and o["inside"] not in self.open:
                return CLOSED
            if math.hypot(o["pos"][0] - rb["x"], o["pos"][1] - rb["y"]) > REACH:
                return OUT_OF_REACH
            if None not in hands:
                return HANDS_FULL
            hands[hands.index(None)] = target
            o.update(held_by=i, on=None, inside=None)
            return OK
        if goal.kind in (PUT_ON, PUT_IN):
            f = self.furniture.get(target)
            if f is None:
                return WRONG if target in self.objects else UNKNOWN
            container = f["class"] in CONTAINERS
            if (goal.kind == PUT_ON) == container:
                return WRONG
            names = [h for h in hands if h is not None and (goal.object in ("", h))]
            if not names:
                return NOT_HELD
            if container and target not in self.open:
                return CLOSED
            if self.reach_furniture(rb, f) > REACH:
                return OUT_OF_REACH
            name = names[0]
            fp = f["footprint"]
            o = self.objects[name]
            o["pos"] = [min(max(rb["x"], fp[0] + 0.1), fp[2] - 0.1), min(max(rb["y"], fp[1] + 0.1), fp[3] - 0.1),
                        f["top_z"] + 0.04 if not container else f["top_z"] / 2]
            o.update(held_by=None, on=None if container else target, inside=target if container else None)
            hands[hands.index(name)] = None
            return OK
        if goal.kind == OPEN:
            f = self.furniture.get(target)
            if f is None or f["class"] not in CONTAINERS:
                return WRONG if (f is not None or target in self.objects) else UNKNOWN
            if self.reach_furniture(rb, f) > REACH:
                return OUT_OF_REACH
            self.open.add(target)
            return OK
        return INVALID

    def satisfied(self):
        done, total = 0, 0
        for g in self.site.get("goals", []):
            total += g["count"]
            placed = sum(1 for o in self.objects.values()
                         if o["cls"] == g["class"] and o["held_by"] is None
                         and (o["on"] if g["relation"] == "on" else o["inside"]) == g["location"])
            done += min(placed, g["count"])
        return done, total

    def answer_cancels(self, rb, service, goals, finished, cancel):
        """An action's cancel service (action_msgs/srv/CancelGoal, `<service>_rq`
        / `_rr`): ERROR_NONE once `cancel` has stopped the goal,
        ERROR_UNKNOWN_GOAL_ID, or ERROR_GOAL_TERMINATED when it finished first."""
        for rq in rb[f"{service}_rq"].take(N=10):
            if not isinstance(rq, m.CancelGoalRequest):
                continue
            gid = bytes(rq.goal_info.goal_id.uuid)
            g = goals.get(gid)
            if g is None:
                code, canceling = 2, []  # ERROR_UNKNOWN_GOAL_ID
            elif finished(g):
                code, canceling = 3, []  # ERROR_GOAL_TERMINATED: it finished first
            else:
                cancel(gid, g)
                code, canceling = 0, [rq.goal_info]
            rb[f"{service}_rr"].write(m.CancelGoalResponse(header=rq.header, return_code=code,
                                                          goals_canceling=canceling))

    def serve(self, i, wall):
        rb = self.robots[i]
        for rq in rb["goal_rq"].take(N=10):
            if not isinstance(rq, m.SendGoalRequest):
                continue
            self.counts["goals"] += 1
            gid = bytes(rq.goal_id.uuid)
            rb["goals"][gid] = {"goal": rq.goal, "done_at": self.sim_t + self.skill_s, "result": None,
                                "status": 4}  # SUCCEEDED once done
            rb["goal_rr"].write(m.SendGoalResponse(header=rq.header, accepted=True, stamp=stamp(wall)))
            if self.log_cmd:
                print(f"FLEET goal {rb['ns']} {wall:.4f}", flush=True)

        def cancel_skill(gid, g):
            # the arm stops where it is: the skill is not carried out
            g["result"], g["status"] = INVALID, 5  # CANCELED
            self.counts["cancelled"] += 1
            if self.log_cmd:
                print(f"FLEET cancel {rb['ns']} {wall:.4f}", flush=True)

        self.answer_cancels(rb, "cancel", rb["goals"], lambda g: g["result"] is not None, cancel_skill)
        for rq in rb["res_rq"].take(N=10):
            if isinstance(rq, m.GetResultRequest):
                rb["waiting"].append((rq.header, bytes(rq.goal_id.uuid)))
        for gid, g in rb["goals"].items():
            if g["result"] is None and self.sim_t >= g["done_at"]:
                g["result"] = self.skill(i, g["goal"])
        still = []
        for header, gid in rb["waiting"]:
            g = rb["goals"].get(gid)
            if g is None or g["result"] is None:
                still.append((header, gid))
                continue
            held = [h or "" for h in rb["hands"]]
            rb["res_rr"].write(m.GetResultResponse(header=header, status=g["status"],
                                                   result=m.SkillResult(code=g["result"], held=held)))
            self.counts["results"] += 1
            del rb["goals"][gid]
        rb["waiting"] = still

    def serve_nav(self, i, wall):
        """Nav2's navigate_to_pose: goals, cancels and results."""
        rb = self.robots[i]
        for rq in rb["nav_goal_rq"].take(N=10):
            if not isinstance(rq, m.NavSendGoalRequest):
                continue
            gid = bytes(rq.goal_id.uuid)
            p = rq.goal.pose
            ok = p.header.frame_id == "map" and all(math.isfinite(v) for v in (p.pose.position.x, p.pose.position.y))
            if ok:
                self.counts["nav_goals"] += 1
                old = rb["nav"]
                if old is not None:  # pre-empted by the new goal
                    rb["nav_goals"][old].update(status=6, error=0, msg="pre-empted by a newer goal")
                rb["nav_goals"][gid] = {"x": p.pose.position.x, "y": p.pose.position.y, "status": None}
                rb["nav"] = gid
                if self.first_cmd is None:
                    self.first_cmd = self.sim_t
                if self.log_cmd:
                    to_go = math.hypot(p.pose.position.x - rb["x"], p.pose.position.y - rb["y"])
                    print(f"FLEET nav {rb['ns']} {wall:.4f} {p.pose.position.x:.2f} {p.pose.position.y:.2f} {to_go:.2f}",
                          flush=True)
            rb["nav_goal_rr"].write(m.NavSendGoalResponse(header=rq.header, accepted=ok, stamp=stamp(wall)))
        for rq in rb["nav_res_rq"].take(N=10):
            if isinstance(rq, m.NavGetResultRequest):
                rb["nav_waiting"].append((rq.header, bytes(rq.goal_id.uuid)))
        still = []
        for header, gid in rb["nav_waiting"]:
            g = rb["nav_goals"].get(gid)
            if g is None:  # never had it, or forgot it: STATUS_UNKNOWN at once
                rb["nav_res_rr"].write(m.NavGetResultResponse(header=header, status=0))
                continue
            if g["status"] is None:
                still.append((header, gid))
                continue
            rb["nav_res_rr"].write(m.NavGetResultResponse(header=header, status=g["status"],
                                                          result=m.NavigateResult(error_code=g["error"],
                                                                                  error_msg=g["msg"])))
        rb["nav_waiting"] = still
        # finished goals nobody waits for are forgotten after a while
        if len(rb["nav_goals"]) > 64:
            for gid in [k for k, g in rb["nav_goals"].items() if g["status"] is not None][:32]:
                del rb["nav_goals"][gid]

    def take_nav_cancels(self, i, wall):
        """Nav2 cancels, read every millisecond with the cmd_vel (so a
        cancel's arrival time is the sample's to within one)."""
        rb = self.robots[i]

        def cancel_nav(gid, g):
            g.update(status=5, error=0, msg="")  # CANCELED: the base stops where it is
            if rb["nav"] == gid:
                rb["nav"] = None
            self.counts["nav_cancelled"] += 1
            if self.log_cmd:
                print(f"FLEET navcancel {rb['ns']} {wall:.4f}", flush=True)

        self.answer_cancels(rb, "nav_cancel", rb["nav_goals"], lambda g: g["status"] is not None, cancel_nav)

    def nav_velocity(self, rb):
        """World velocity towards the navigation goal under way (None: no goal);
        reaching it ends the goal SUCCEEDED."""
        gid = rb["nav"]
        if gid is None:
            return None
        g = rb["nav_goals"][gid]
        dx, dy = g["x"] - rb["x"], g["y"] - rb["y"]
        d = math.hypot(dx, dy)
        if d < 0.01:
            g.update(status=4, error=0, msg="")
            rb["nav"] = None
            self.counts["nav_reached"] += 1
            return (0.0, 0.0)
        v = min(SPEED, d / FRAME_DT)
        return (dx / d * v, dy / d * v)

    def read_commands(self, wall):
        """Takes every robot's new cmd_vel; with --log-cmd, prints each
        change between moving and zero with its arrival time (read every
        millisecond, so the time is the sample's to within one)."""
        for i, rb in enumerate(self.robots):
            self.take_nav_cancels(i, wall)
            for tw in rb["cmd_vel"].take(N=50):
                if not isinstance(tw, m.Twist):
                    continue
                cmd = (tw.linear.x, tw.linear.y, tw.angular.z)
                moving = any(abs(v) > 1e-6 for v in cmd)
                if self.log_cmd and moving != rb.get("moving", False):
                    print(f"FLEET cmd {rb['ns']} {'move' if moving else 'zero'} {wall:.4f}", flush=True)
                rb["moving"] = moving
                self.counts["cmd_vel_moving"] += int(moving)
                rb["cmd"] = cmd
                rb["cmd_at"] = wall
                if moving and self.first_cmd is None:
                    self.first_cmd = self.sim_t
                self.counts["cmd_vel"] += 1

    def step(self, wall):
        """One frame: skills, motion, sensors and truth out."""
        for i, rb in enumerate(self.robots):
            self.serve(i, wall)
            self.serve_nav(i, wall)
            fwd, left, turn = rb["cmd"] if wall - rb["cmd_at"] < CMD_TIMEOUT_S else (0.0, 0.0, 0.0)
            c, s = math.cos(rb["yaw"]), math.sin(rb["yaw"])
            vx, vy = c * fwd - s * left, s * fwd + c * left
            nav = self.nav_velocity(rb)
            if nav is not None and not any(abs(v) > 1e-6 for v in (fwd, left, turn)):
                # Nav2 drives (a moving cmd_vel, e.g. teleop, would win)
                vx, vy = nav
                if math.hypot(vx, vy) > 1e-6:
                    rb["yaw"] = math.atan2(vy, vx)
            v = math.hypot(vx, vy)
            if v > SPEED:
                vx, vy = vx * SPEED / v, vy * SPEED / v
            nx, ny = rb["x"] + vx * FRAME_DT, rb["y"] + vy * FRAME_DT
            if self.room_of(nx, ny) is not None or self.in_door(nx, ny):
                rb["distance"] += math.hypot(nx - rb["x"], ny - rb["y"])
                rb["x"], rb["y"] = nx, ny
            rb["yaw"] += turn * FRAME_DT
            for name in rb["hands"]:
                if name:
                    self.objects[name]["pos"] = [rb["x"], rb["y"], 0.8]
        for i, rb in enumerate(self.robots):
            self.publish(i, rb, wall)
        done, total = self.satisfied()
        self.truth.write(m.EpisodeTruth(stamp=stamp(wall), satisfied=done, total=total, done=total > 0 and done == total))
        return total > 0 and done == total

    def in_door(self, x, y):
        return any(math.hypot(x - d["x"], y - d["y"]) <= d["width"] / 2 + 0.3 for d in self.site["doors"])

    def publish(self, i, rb, wall):
        if self.fault("pause", i):
            return
        if self.fault("slow", i) and wall - rb["last_odom"] < 1.0:
            return
        rb["last_odom"] = wall
        sx, sy, syaw = rb["start"]
        # odom frame: origin at the start pose
        dx, dy = rb["x"] - sx, rb["y"] - sy
        c, s = math.cos(-syaw), math.sin(-syaw)
        ox, oy, oyaw = c * dx - s * dy, s * dx + c * dy, rb["yaw"] - syaw
        if self.fault("nan", i):
            ox = float("nan")
        if self.fault("jump", i):
            ox += 10.0
        od = m.Odometry(header=m.Header(stamp=stamp(wall), frame_id=f"{rb['ns']}/odom"),
                        child_frame_id=f"{rb['ns']}/base_link")
        od.pose.pose.position = m.Point(x=ox, y=oy, z=0.0)
        od.pose.pose.orientation = quat(oyaw)
        rb["odom"].write(od)
        self.tf.write(m.TFMessage(transforms=[m.TransformStamped(
            header=m.Header(stamp=stamp(wall), frame_id="map"), child_frame_id=f"{rb['ns']}/odom",
            transform=m.Transform(translation=m.Vector3(x=sx, y=sy, z=0.0), rotation=quat(syaw)))]))
        room = self.room_of(rb["x"], rb["y"])
        dets = []
        c, s = math.cos(-rb["yaw"]), math.sin(-rb["yaw"])
        for name, o in self.objects.items():
            if o["held_by"] == i or (o["inside"] and o["inside"] not in self.open):
                continue
            px, py, pz = o["pos"]
            if math.hypot(px - rb["x"], py - rb["y"]) > SENSOR_RANGE or self.room_of(px, py) != room:
                continue
            lx, ly = c * (px - rb["x"]) - s * (py - rb["y"]), s * (px - rb["x"]) + c * (py - rb["y"])
            h = m.ObjectHypothesisWithPose(hypothesis=m.ObjectHypothesis(class_id=o["cls"], score=0.9))
            h.pose.pose.position = m.Point(x=lx, y=ly, z=pz)
            dets.append(m.Detection3D(header=m.Header(stamp=stamp(wall), frame_id=f"{rb['ns']}/base_link"),
                                      results=[h], id=name))
        rb["det"].write(m.Detection3DArray(header=m.Header(stamp=stamp(wall), frame_id=f"{rb['ns']}/base_link"),
                                           detections=dets))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("site")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--fault", action="append", default=[], help="KIND:ROBOT@SECONDS")
    ap.add_argument("--max-s", type=float, default=300.0, help="give up after this many wall seconds")
    ap.add_argument("--log-cmd", action="store_true",
                    help="print each cmd_vel change between moving and zero, each goal and each cancel")
    ap.add_argument("--skill-s", type=float, default=SKILL_S, help="simulated seconds a skill takes")
    a = ap.parse_args()
    faults = []
    for f in a.fault:
        kind, rest = f.split(":", 1)
        robot, at = rest.split("@", 1)
        faults.append((kind, int(robot), float(at)))
    with open(a.site) as fh:
        site = json.load(fh)
    dp = DomainParticipant(a.domain)
    fleet = Fleet(site, dp, a.speedup, faults)
    fleet.log_cmd = a.log_cmd
    fleet.skill_s = a.skill_s
    print(f"FLEET up: {len(fleet.robots)} robots, domain {a.domain}, speedup {a.speedup}", flush=True)
    period = FRAME_DT / a.speedup
    start = time.monotonic()
    nxt = start
    done_at = None
    while time.monotonic() - start < a.max_s:
        wall = time.time()
        t = fleet.since_driven()
        if t is not None and any(k == "die" and t >= at for (k, _, at) in faults):
            print("FLEET dying (fault)", flush=True)
            os._exit(3)
        fleet.read_commands(wall)
        if time.monotonic() < nxt:
            time.sleep(min(0.001, max(0.0, nxt - time.monotonic())))
            continue
        nxt += period
        done = fleet.step(wall)
        fleet.sim_t += FRAME_DT
        if done and done_at is None:
            done_at = time.monotonic()
            sat, total = fleet.satisfied()
            print(f"FLEET goal met: {sat}/{total} at {fleet.sim_t:.1f} s simulated", flush=True)
        if done_at is not None and time.monotonic() - done_at > 3.0:
            break
    dist = " ".join(f"{rb['ns']}={rb['distance']:.2f}" for rb in fleet.robots)
    sat, total = fleet.satisfied()
    c = fleet.counts
    print(f"FLEET done: satisfied {sat}/{total} cmd_vel={c['cmd_vel']} cmd_vel_moving={c['cmd_vel_moving']} "
          f"goals={c['goals']} results={c['results']} cancelled={c['cancelled']} nav_goals={c['nav_goals']} "
          f"nav_cancelled={c['nav_cancelled']} nav_reached={c['nav_reached']} distance {dist}", flush=True)
    return 0 if total > 0 and sat == total else 1


if __name__ == "__main__":
    sys.exit(main())
