#!/bin/sh
# The Python clients the tests run (zenoh-python for the subscribers, pymavlink for MAVLink in
# and out, rosbags to decode ROS 2 CDR) installed into .venv/ at the repository root, never
# into the system Python; the tests run .venv/bin/python3 when it exists. Debian and Ubuntu
# ship python3 without ensurepip unless python3-venv is installed: the venv is then made
# without pip, and pip is brought in as a wheel from PyPI and run from the wheel itself to
# install itself.
set -eu
cd "$(dirname "$0")/.."
venv=.venv

if [ ! -x "$venv/bin/python3" ] || ! "$venv/bin/python3" -m pip --version >/dev/null 2>&1; then
    rm -rf "$venv"
    if [ -n "${GINS_VENV_WITHOUT_ENSUREPIP:-}" ] || ! python3 -m venv "$venv" >/dev/null 2>&1; then
        rm -rf "$venv"
        python3 -m venv --without-pip "$venv"
        wheel_dir=$(mktemp -d)
        "$venv/bin/python3" - "$wheel_dir" <<'EOF'
import json, sys, urllib.parse, urllib.request
index = urllib.request.urlopen("https://pypi.org/pypi/pip/json")
wheel = next(f for f in json.load(index)["urls"] if f["packagetype"] == "bdist_wheel")
url = urllib.parse.urljoin(index.geturl(), wheel["url"])
urllib.request.urlretrieve(url, f"{sys.argv[1]}/{wheel['filename']}")
EOF
        wheel=$(ls "$wheel_dir"/pip-*.whl)
        "$venv/bin/python3" "$wheel/pip" install -q --no-index "$wheel"
        rm -rf "$wheel_dir"
    fi
fi
"$venv/bin/python3" -m pip install -q -r examples/requirements.txt
