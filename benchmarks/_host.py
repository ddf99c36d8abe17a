"""What every benchmark table prints beside its numbers: the host's CPU model."""

import subprocess


def cpu_model() -> str:
    """The "Model name" line of lscpu ("unknown" where lscpu is missing)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"
