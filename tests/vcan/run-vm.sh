#!/bin/bash
# Boot a throw-away Debian kernel under QEMU with a real SocketCAN vcan0 and run one
# script in it. The guest sees this machine's / read-only (9p; /tmp included, so a
# checkout or venv there works; TMPDIR is /run), chroots into it, and
# writes its results to $OUT (a writable 9p share). No network device.
#
#   run-vm.sh GUEST_SCRIPT OUT_DIR       exit status: the guest script's (99: no answer)
#
# Needs root for apt (qemu-system-x86 busybox-static cpio kmod can-utils; exit 97 when
# they or the kernel cannot be had); caches the kernel in
# $HEXAPOD_VM_CACHE (default /var/cache/hexapod-vcan-vm). KVM is not used: this machine
# kind's /dev/kvm cannot run a stock kernel, so QEMU emulates (TCG).
set -euo pipefail
script=$(readlink -f "$1"); out=$(readlink -f "$2")
cache=${HEXAPOD_VM_CACHE:-/var/cache/hexapod-vcan-vm}
mkdir -p "$out" "$cache/deb"
log() { echo "[vcan-vm $(date +%T)] $*" >&2; }

missing=""
for tool in qemu-system-x86_64:qemu-system-x86 busybox:busybox-static cpio:cpio depmod:kmod candump:can-utils; do
    command -v "${tool%%:*}" >/dev/null 2>&1 || missing="$missing ${tool#*:}"
done
# the initramfs holds busybox alone, so it must be the static build: Debian's plain
# busybox package (which initramfs-tools pulls in) is linked dynamically, and a guest
# booted with it stops at once ("Failed to execute /init (error -2)")
if command -v busybox >/dev/null 2>&1 && ldd "$(command -v busybox)" >/dev/null 2>&1; then
    missing="$missing busybox-static"
fi
if [ -n "$missing" ]; then
    log "installing$missing"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null; } \
        || { log "cannot install$missing"; exit 97; }
fi

# The kernel: a generic 6.1 amd64 image (the -cloud- flavour has no CAN), pinned by
# HEXAPOD_VM_KERNEL or the newest one the package lists offer.
if [ ! -s "$cache/vmlinux" ]; then
    pkg=${HEXAPOD_VM_KERNEL:-}
    if [ -z "$pkg" ]; then
        pkg=$(apt-cache search --names-only '^linux-image-6\.1\.0-[0-9]+-amd64$' | awk '{print $1}' | sort -V | tail -1)
        [ -n "$pkg" ] || { apt-get update -qq; pkg=$(apt-cache search --names-only '^linux-image-6\.1\.0-[0-9]+-amd64$' | awk '{print $1}' | sort -V | tail -1); }
    fi
    [ -n "$pkg" ] || { log "no linux-image-6.1 package to be had"; exit 97; }
    log "kernel package $pkg"
    (cd "$cache/deb" && apt-get download -qq -o APT::Sandbox::User=root "$pkg") || { log "cannot download $pkg"; exit 97; }
    rm -rf "$cache/root" && mkdir -p "$cache/root"
    dpkg-deb --fsys-tarfile "$cache"/deb/"$pkg"_*.deb | tar -x -C "$cache/root" --wildcards \
        './boot/vmlinuz-*' './lib/modules/*/modules.*' './lib/modules/*/kernel/net/can' \
        './lib/modules/*/kernel/drivers/net/can/vcan.ko*' './lib/modules/*/kernel/drivers/net/can/dev' \
        './lib/modules/*/kernel/net/9p' './lib/modules/*/kernel/fs/9p' './lib/modules/*/kernel/fs/netfs' \
        './lib/modules/*/kernel/fs/fscache' './lib/modules/*/kernel/drivers/virtio'
    kver=$(ls "$cache/root/lib/modules")
    depmod -b "$cache/root" "$kver"
    # boot the ELF inside vmlinuz directly: no real-mode setup, no in-guest decompression
    python3 - "$cache/root/boot/vmlinuz-$kver" "$cache/vmlinux" <<'PY'
import lzma, sys
blob = open(sys.argv[1], "rb").read()
at = blob.find(b"\xfd7zXZ\x00")
while at >= 0:
    try:
        elf = lzma.LZMADecompressor().decompress(blob[at:])
        if elf[:4] == b"\x7fELF":
            open(sys.argv[2], "wb").write(elf)
            break
    except lzma.LZMAError:
        pass
    at = blob.find(b"\xfd7zXZ\x00", at + 1)
else:
    sys.exit("no XZ-compressed ELF in the kernel image")
PY
fi
kver=$(ls "$cache/root/lib/modules"); mods="$cache/root/lib/modules/$kver"

# The initramfs: static busybox, the CAN/9p/virtio modules in dependency order, /init.
ir=$(mktemp -d); trap 'rm -rf "$ir"' EXIT
mkdir -p "$ir"/{bin,dev,proc,sys,host}
cp "$(command -v busybox)" "$ir/bin/"
for a in sh mount insmod chroot poweroff sync cut mkdir; do ln -s busybox "$ir/bin/$a"; done
: > "$ir/order"
need() {
    local line dep
    line=$(grep -E "(^|/)$1\.ko(\.xz|\.zst)?:" "$mods/modules.dep")
    for dep in $(echo "${line#*:}" | tr ' ' '\n' | tac) "${line%%:*}"; do
        grep -qx "$dep" "$ir/order" || echo "$dep" >> "$ir/order"
    done
}
for m in virtio_pci 9pnet_virtio 9p vcan can-raw can-bcm; do need "$m"; done
while read -r m; do
    mkdir -p "$ir/lib/modules/$(dirname "$m")"
    case $m in
        *.xz) xz -dc "$mods/$m" > "$ir/lib/modules/${m%.xz}" ;;
        *.zst) zstd -qdc "$mods/$m" > "$ir/lib/modules/${m%.zst}" ;;
        *) cp "$mods/$m" "$ir/lib/modules/$m" ;;
    esac
done < "$ir/order"
sed -i 's/\.ko\.\(xz\|zst\)$/.ko/' "$ir/order"
cat > "$ir/init" <<INIT
#!/bin/sh
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
while read -r m; do insmod /lib/modules/\$m || echo "init: insmod \$m failed"; done < /order
o=trans=virtio,version=9p2000.L,msize=262144
mount -t 9p -o \$o,ro hostroot /host || echo "init: cannot mount the host root"
mount -t proc proc /host/proc; mount -t sysfs sys /host/sys; mount -t devtmpfs dev /host/dev
mount -t tmpfs run /host/run; mkdir -p /host/dev/shm && mount -t tmpfs shm /host/dev/shm
mkdir -p /host$out && mount -t 9p -o \$o outshare /host$out || echo "init: cannot mount the results share"
echo "init: guest up at \$(cut -d' ' -f1 /proc/uptime) s"
chroot /host /usr/bin/env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    HOME=/root TMPDIR=/run PYTHONDONTWRITEBYTECODE=1 NUMBA_CACHE_DIR=/run/numba NUMBA_CPU_NAME=generic OUT=$out \
    /bin/sh -c 'ip link add dev vcan0 type vcan && ip link set up vcan0 && exec /bin/sh $script'
echo \$? > /host$out/guest.rc
echo "init: guest done at \$(cut -d' ' -f1 /proc/uptime) s"
sync; poweroff -f
INIT
chmod +x "$ir/init"
(cd "$ir" && find . | cpio -o -H newc --quiet) > "$ir.cpio"
rm -f "$out/guest.rc"
log "booting (TCG)"
timeout "${HEXAPOD_VM_TIMEOUT:-840}" qemu-system-x86_64 -accel tcg,thread=multi -cpu max -m 1536 -smp 2 \
    -nographic -no-reboot -nic none -kernel "$cache/vmlinux" -initrd "$ir.cpio" \
    -append "console=ttyS0 quiet panic=-1" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -virtfs local,path="$out",mount_tag=outshare,security_model=none \
    < /dev/null > "$out/console.log" 2>&1 || true
rm -f "$ir.cpio"
rc=$(cat "$out/guest.rc" 2>/dev/null || echo 99)
log "guest exit status $rc"
exit "$rc"
