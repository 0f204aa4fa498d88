"""srwbc_viz: the singularity-robust whole-body controller, live in the browser.

    python app.py                    # default robot, free scenario, http://127.0.0.1:8080
    python app.py --port 8081 --scenario sim1
    python app.py --host 0.0.0.0     # reachable from other machines

Same as ``srwbc-viz serve``.
"""

import sys

from srwbc_viz.cli import main

if __name__ == "__main__":
    sys.exit(main(["serve", *sys.argv[1:]]))
