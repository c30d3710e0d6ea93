"""The numpy peer of the `fit_command` benchmark: circuitpython-mag-cal's ellipsoid fit of a
sample file loaded with numpy, as a user of that library calibrates a magnetometer.

Usage: python3 benches/peer/numpy_peer.py ROTATION.csv [REPEATS]
(`pip install numpy circuitpython-mag-cal`). Prints the median wall time of load + fit.
"""

import statistics
import sys
import time

import numpy as np
from mag_cal import Sensor


def once(path):
    start = time.perf_counter()
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(4, 5, 6))
    sensor = Sensor()
    sensor.fit_ellipsoid(data)
    return time.perf_counter() - start


def main():
    path = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    times = [once(path) for _ in range(repeats)]
    print(f"numpy peer: median {statistics.median(times) * 1e3:.0f} ms over {repeats} runs "
          f"(min {min(times) * 1e3:.0f} ms)")


if __name__ == "__main__":
    main()
