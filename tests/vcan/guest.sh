# Runs inside the VM (see run-vm.sh): vcan0 is up, $OUT is writable, job.env in it names
# the project's Python and the programs. The simulator and the streamer run as separate
# processes, the bus recorded by candump, twice against the same simulator (each start
# of a Python process costs minutes when the host is busy):
#   1. a whole job;  2. a longer job during which the simulator is killed.
set -u
. "$OUT/job.env"
cd "$OUT"
# the kernels the host compiled for a generic CPU (no compiling under emulation)
mkdir -p /run/numba && cp -r numba/. /run/numba/
up() {  # wait (emulation is slow) until the simulator says it listens
    i=0
    while ! grep -q "6 drives" "$1" 2>/dev/null; do
        sleep 0.5; i=$((i + 1))
        if [ $i -gt 600 ]; then echo "simulator did not start" >> "$1"; return 1; fi
    done
}
# the cycle and the heartbeat follow the guest's measured speed and timer lateness
# (tests/vcan/calibrate.py): at most MAX_RATE, slower when it runs slower
echo $($PY "$CALIBRATE" "$MAX_RATE" "$MIN_RATE") > calibration
RATE=$(cut -d' ' -f3 calibration); HEARTBEAT=$(cut -d' ' -f4 calibration)
bus="-i socketcan -c vcan0 --rate $RATE"
master="--sync periodic --heartbeat $HEARTBEAT --sdo-timeout 10"  # SDOs: no deadline here

candump -L vcan0 > bus1.log & dump=$!
$PY -m postproc.cli sim $bus > sim1.log 2>&1 & sim=$!
up sim1.log
date +%s.%N > t1_start
$PY -m postproc.cli stream "$PROG" $bus $master --report stream1.json > stream1.log 2>&1
echo $? > stream1.rc
date +%s.%N > t1_end
sleep 0.5; kill $dump

candump -L vcan0 > bus2.log & dump=$!
$PY -m postproc.cli stream "$LONG" $bus $master > stream2.log 2>&1 & stream=$!
i=0  # kill the simulator once some 20 SYNCs have gone by (7 s at the slowest cycle)
while [ $i -lt 4000 ]; do  # (the streamer itself may take minutes to start)
    n=$(grep -c ' 080#' bus2.log 2>/dev/null); [ "${n:-0}" -ge 20 ] && break
    sleep 0.1; i=$((i + 1))
done
kill -9 $sim
date +%s.%N > killed_at
wait $stream
echo $? > stream2.rc
sleep 0.5; kill $dump
exit 0
