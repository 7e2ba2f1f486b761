#!/usr/bin/env python3
"""Writes gps.csv and imu.csv of a synthetic car lap (a 150 m x 80 m stadium loop at 8 m/s,
Malaga), with GPS noise, an outage and one multipath jump, for `orbis import csv`.
This sample predates the simulator (`orbis simulate`), which will replace it."""
import math, random

random.seed(7)
LAT0, LON0, ALT0 = 36.7213, -4.4214, 20.0
R_EARTH = 6378137.0
STRAIGHT, RADIUS, SPEED = 150.0, 40.0, 8.0
LENGTH = 2 * STRAIGHT + 2 * math.pi * RADIUS
T0 = 1700000000.0


def pose(s):
    """Position (east, north) and heading on the loop at arc length s."""
    s %= LENGTH
    if s < STRAIGHT:
        return s, 0.0, 0.0
    s -= STRAIGHT
    if s < math.pi * RADIUS:
        a = s / RADIUS
        return STRAIGHT + RADIUS * math.sin(a), RADIUS - RADIUS * math.cos(a), a
    s -= math.pi * RADIUS
    if s < STRAIGHT:
        return STRAIGHT - s, 2 * RADIUS, math.pi
    s -= STRAIGHT
    a = s / RADIUS
    return -RADIUS * math.sin(a), RADIUS + RADIUS * math.cos(a), math.pi + a


duration = LENGTH / SPEED
with open("imu.csv", "w") as f:
    f.write("time_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n")
    n = int(duration * 100)
    for i in range(n):
        t = i / 100.0
        s = SPEED * t
        _, _, h1 = pose(s)
        _, _, h2 = pose(s + SPEED * 0.01)
        dh = (h2 - h1 + math.pi) % (2 * math.pi) - math.pi
        yaw_rate = dh / 0.01
        lateral = SPEED * yaw_rate  # centripetal, towards the left (+y)
        g = lambda: random.gauss(0, 0.02)
        f.write("%.3f,%.5f,%.5f,%.5f,%.4f,%.4f,%.4f\n" % (
            T0 + t, random.gauss(0, 0.002), random.gauss(0, 0.002), yaw_rate + random.gauss(0, 0.002),
            g(), lateral + g(), 9.81 + g()))

with open("gps.csv", "w") as f:
    f.write("time_s,latitude_deg,longitude_deg,altitude_m,fix_quality,hdop,satellites\n")
    n = int(duration * 5)
    for i in range(n):
        t = i / 5.0
        e, nn, _ = pose(SPEED * t)
        if 30.0 <= t < 35.0:  # outage: the receiver reports no fix
            f.write("%.3f,nan,nan,nan,0,99.0,3\n" % (T0 + t))
            continue
        e += random.gauss(0, 1.5)
        nn += random.gauss(0, 1.5)
        if abs(t - 50.0) < 1e-6:
            e += 30.0  # one multipath jump
        lat = LAT0 + math.degrees(nn / R_EARTH)
        lon = LON0 + math.degrees(e / (R_EARTH * math.cos(math.radians(LAT0))))
        f.write("%.3f,%.9f,%.9f,%.2f,1,%.2f,%d\n" % (
            T0 + t, lat, lon, ALT0 + random.gauss(0, 2.0), random.uniform(0.8, 1.6), random.randint(6, 11)))
