#!/usr/bin/env bash
set -euo pipefail
echo "make bench: no benchmarks yet" >&2
exit 1
