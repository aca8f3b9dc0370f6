"""Write examples/reach_avoid.csv: a robot drives around the obstacle to the goal and parks.

Run: python examples/make_reach_avoid_trace.py   (the CSV it writes is the README's main-job input)
"""

from pathlib import Path

import numpy as np

dt = 0.1
t = np.arange(0.0, 12.0 + dt / 2, dt)
# Waypoints: along the bottom edge, up the right side, slowing down near the goal, then parked.
way_t = np.array([0.0, 3.5, 5.5, 7.5, 12.0])
way_x = np.array([0.5, 4.3, 4.5, 4.5, 4.5])
way_y = np.array([0.5, 0.6, 3.3, 4.5, 4.5])
x = np.interp(t, way_t, way_x)
y = np.interp(t, way_t, way_y)
v = np.hypot(np.gradient(x, dt), np.gradient(y, dt))
out = Path(__file__).with_name("reach_avoid.csv")
np.savetxt(out, np.column_stack([t, x, y, v]), delimiter=",", header="time,x,y,v", comments="", fmt="%.6g")
print(f"wrote {out} ({t.size} samples, dt = {dt} s)")
