#!/bin/bash
# PID 1 of the vcan guest (tools/vcan/runner.py boots it with init=<this file>).
#
# The guest's / is the host's root over 9p, read-only; the runner's writable results share is
# mounted on /run/results and holds job.sh (environment, directory and the test command). This
# script sets up vcan0, runs the job, writes its exit code to the share and powers off. It writes
# "rc" only after the tests ran: a missing rc is a failure for the runner, never a pass.
set -u
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
RESULTS=/run/results

power_off() {
    sync
    # Writes to sysrq-trigger are allowed whatever kernel.sysrq says; qemu runs with -no-reboot,
    # so should this fail and init exit, the panic (panic=-1) ends qemu too.
    echo o >/proc/sysrq-trigger
    sleep 30
    exit 1
}

guest_error() {
    echo "vcan guest: $*" >/dev/console
    if mountpoint -q "$RESULTS"; then
        echo "$*" >"$RESULTS/guest-error"
    fi
    power_off
}

# The initramfs moves its /proc, /sys, /dev and /run (a tmpfs) onto the new root: mount only
# what is not there yet.
mountpoint -q /proc || mount -t proc proc /proc
mountpoint -q /sys || mount -t sysfs sysfs /sys
mountpoint -q /dev || mount -t devtmpfs devtmpfs /dev
mountpoint -q /run || mount -t tmpfs -o mode=0755 tmpfs /run
mkdir -p /dev/shm /dev/pts "$RESULTS" /run/home /run/tmp
mountpoint -q /dev/shm || mount -t tmpfs -o mode=1777 tmpfs /dev/shm
mountpoint -q /dev/pts || mount -t devpts devpts /dev/pts
exec </dev/null >/dev/console 2>&1

mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 results "$RESULTS" ||
    guest_error "cannot mount the results share"
[ -r "$RESULTS/job.sh" ] || guest_error "no job.sh on the results share"

ip link set lo up || guest_error "cannot bring up lo"
modprobe -a can can_raw vcan || guest_error "modprobe can can_raw vcan failed (kernel $(uname -r))"
ip link add dev vcan0 type vcan || guest_error "ip link add vcan0 type vcan failed"
ip link set vcan0 mtu 72 || guest_error "cannot set vcan0 to CAN FD mtu 72"
ip link set vcan0 up || guest_error "cannot bring up vcan0"
read -r started _ </proc/uptime
echo "vcan guest: kernel $(uname -r), $(nproc) CPUs, vcan0 up ${started} s after boot; running the job"

# The job's output goes to the console (the runner streams it) and to the share.
bash "$RESULTS/job.sh" 2>&1 | tee "$RESULTS/output.log"
rc=${PIPESTATUS[0]}
echo "$rc" >"$RESULTS/rc.tmp" && mv "$RESULTS/rc.tmp" "$RESULTS/rc"
read -r ended _ </proc/uptime
echo "$started $ended" >"$RESULTS/uptime"
echo "vcan guest: job exit code $rc after ${started}..${ended} s of guest uptime; powering off"
power_off
