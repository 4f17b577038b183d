#!/bin/bash
# two workers (one per core); each runs its list sequentially
cd /work/main && source /work/venv/bin/activate
export PYTHONPATH=.
w1() { for a in "$@"; do python research/reach/run_case.py $a; done; }
w1 "phys-hover reentry 1 60" "paper-hover reentry 1 60" "phys-24-0.0019 reentry 1 60" "phys-delay-0.25 reentry 1 60" "phys-delay-0.5 reentry 1 60" "phys-24-0.003 reentry 1 60" "phys-hover reentry 1 80" > /tmp/reach/w1.log 2>&1 &
w1 "phys-hover avoid 2 60" "phys-delay-0.25 avoid 2 60" "phys-delay-0.5 avoid 2 60" "phys-24-0.003 avoid 2 60" "phys-hover avoid 2 80" > /tmp/reach/w2.log 2>&1 &
wait
