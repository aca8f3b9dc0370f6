"""What every benchmark table prints first: the CPU it ran on (machines of one kind differ ~2x)."""

import os
import platform


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_line() -> str:
    """``CPU: <model>, <n> cores, load <1-min>`` for a table's header."""
    try:
        load = f", load {os.getloadavg()[0]:.1f}"
    except OSError:
        load = ""
    return f"CPU: {cpu_model()}, {os.cpu_count()} cores{load}"
