"""Run a command with a real SocketCAN ``vcan0`` and the kernel's J1939 stack, in a VM if the host has none.

``python -m tools.vcan_vm [--rwdir DIR ...] -- COMMAND...`` boots Debian's stock kernel (which builds vcan,
can-raw and can-j1939 as modules) under QEMU with software emulation, on this machine's own root filesystem
shared read-only over 9p (virtme-ng), loads those modules, brings ``vcan0`` up and runs COMMAND in the
current folder. Only the folders given with ``--rwdir`` are writable inside. Where the host kernel already
has ``vcan0`` (or can make it), ``--direct-if-possible`` runs COMMAND here instead.

The kernel, a static busybox (virtme-ng's initramfs) and can-utils (``candump``, ``cansend``) are fetched
with ``apt-get download`` and unpacked into the cache (``$FUME_VM_CACHE``, default
``~/.cache/fume-hil/vm``) once; QEMU, kmod (``depmod``, ``modprobe``) and virtme-ng must be installed
(``--prepare --install`` installs the first two with apt-get when run as root). Exit status: COMMAND's,
or 2 when no VM can be had (the line says why).
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from fume_hil.errors import InputError

KERNEL_META_PACKAGE = "linux-image-amd64"  # depends on the current linux-image-<abi>-amd64
HOST_PACKAGES = ("qemu-system-x86", "kmod")
GUEST_MODULES = ("vcan", "can-raw", "can-j1939")
INTERFACE = "vcan0"
DEFAULT_MEMORY = "2G"
STATUS_FILE = "status"
# Under CPU emulation a process can lose the CPU for seconds: the guest's sockets get receive queues of
# several seconds of bus traffic (the default 208 KiB holds about 270 CAN frames), so nothing is dropped.
GUEST_RECEIVE_QUEUE_BYTES = 8 << 20


def cache_dir() -> Path:
    configured = os.environ.get("FUME_VM_CACHE")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fume-hil" / "vm"


@dataclass(frozen=True)
class VmKit:
    """What a boot needs, all unpacked in the cache."""

    kernel_image: Path
    busybox: Path
    can_utils_bin: Path

    @property
    def kernel_version(self) -> str:
        return self.kernel_image.name.removeprefix("vmlinuz-")


def host_has_vcan() -> bool:
    """True when ``vcan0`` is up here, or was made so now (root, and a kernel with the vcan module)."""
    if Path("/sys/class/net", INTERFACE).exists():
        return True
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    steps = (
        ["modprobe", "vcan"],
        ["ip", "link", "add", INTERFACE, "type", "vcan"],
        ["ip", "link", "set", INTERFACE, "up"],
    )
    for step in steps:
        if shutil.which(step[0]) is None or subprocess.run(step, capture_output=True).returncode != 0:
            return False
    return True


def missing_host_tools() -> list[str]:
    needs = {"qemu-system-x86_64": "qemu-system-x86", "depmod": "kmod", "vng": "virtme-ng (pip)"}
    return [package for tool, package in needs.items() if _which(tool) is None]


def _which(tool: str) -> str | None:
    """On PATH, or beside this Python (a venv's scripts are there even when it is not activated)."""
    return shutil.which(tool) or shutil.which(tool, path=str(Path(sys.executable).parent))


def install_host_packages() -> None:
    """apt-get install QEMU and kmod (root only); updates the package lists once if the first try fails."""
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise InputError("--install", "needs root and apt-get")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    install = ["apt-get", "install", "-y", "-qq", "--no-install-recommends", *HOST_PACKAGES]
    if subprocess.run(install, env=env, capture_output=True).returncode == 0:
        return
    subprocess.run(["apt-get", "update", "-qq"], env=env, capture_output=True)
    done = subprocess.run(install, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise InputError("apt-get install", done.stderr.strip().splitlines()[-1])


def _unpacked(cache: Path, package: str, folder: str) -> Path:
    """``apt-get download`` ``package`` and ``dpkg -x`` it into ``cache/folder`` (skipped when there)."""
    target = cache / folder
    if target.is_dir():
        return target
    if shutil.which("apt-get") is None or shutil.which("dpkg") is None:
        raise InputError(package, "not in the cache and no apt-get/dpkg to fetch it")
    with tempfile.TemporaryDirectory(dir=cache) as download:
        download_deb = ["apt-get", "download", package]
        fetched = subprocess.run(download_deb, cwd=download, capture_output=True, text=True)
        debs = list(Path(download).glob("*.deb"))
        if fetched.returncode != 0 or not debs:
            last = (fetched.stderr.strip().splitlines() or ["no .deb"])[-1]
            raise InputError(f"apt-get download {package}", last)
        unpacking = Path(download) / "root"
        subprocess.run(["dpkg", "-x", str(debs[0]), str(unpacking)], check=True)
        unpacking.rename(target)  # whole or not at all: a half-unpacked folder is never taken for done
    return target


def _kernel_package() -> str:
    shown = subprocess.run(["apt-cache", "depends", KERNEL_META_PACKAGE], capture_output=True, text=True)
    for line in shown.stdout.splitlines():
        name = line.strip().removeprefix("Depends:").strip()
        if name.startswith("linux-image-") and name != KERNEL_META_PACKAGE:
            return f"{name}-unsigned"
    raise InputError(KERNEL_META_PACKAGE, "apt-cache names no kernel it depends on (run apt-get update)")


def prepare(cache: Path | None = None) -> VmKit:
    """Fetch and unpack what a boot needs into the cache; later calls find it there and fetch nothing."""
    cache = cache or cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    kernels = sorted((cache / "kernel" / "boot").glob("vmlinuz-*"))
    if not kernels:
        _unpacked(cache, _kernel_package(), "kernel")
        kernels = sorted((cache / "kernel" / "boot").glob("vmlinuz-*"))
    busybox = _unpacked(cache, "busybox-static", "busybox") / "bin" / "busybox"
    return VmKit(kernels[-1], busybox, can_utils_bin(cache))


def can_utils_bin(cache: Path | None = None) -> Path:
    """Where Debian's can-utils (candump, cansend) are: unpacked into the cache, fetched if need be."""
    cache = cache or cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    return _unpacked(cache, "can-utils", "can-utils") / "usr" / "bin"


def unavailable_reason(cache: Path | None = None) -> str | None:
    """Why no vcan can be had here (neither natively nor in a VM), or None when one can."""
    if host_has_vcan():
        return None
    missing = missing_host_tools()
    if missing:
        return f"no vcan0 in this kernel and no VM: missing {', '.join(missing)}"
    try:
        prepare(cache)
    except InputError as err:
        return f"no vcan0 in this kernel and no VM: {err}"
    return None


def guest_script(kit: VmKit, command: str, cwd: Path, status: Path) -> str:
    """The shell script the VM runs: modules, ``vcan0`` up, then the command; its exit status to a file
    (virtme-ng's own exit status does not carry the command's)."""
    modules = " && ".join(f"modprobe {name}" for name in GUEST_MODULES)
    return "\n".join(
        [
            "#!/bin/sh",
            f"{modules} || exit 1",
            f"echo {GUEST_RECEIVE_QUEUE_BYTES} > /proc/sys/net/core/rmem_default",
            f"ip link add {INTERFACE} type vcan && ip link set {INTERFACE} up || exit 1",
            f"export PATH={shlex.quote(str(kit.can_utils_bin))}:$PATH",
            f"cd {shlex.quote(str(cwd))} || exit 1",
            command,
            f"echo $? > {shlex.quote(str(status))}",
            "",
        ]
    )


def run_in_vm(
    command: str,
    rwdirs: list[Path],
    kit: VmKit | None = None,
    memory: str = DEFAULT_MEMORY,
    timeout_s: float = 900.0,
    log: Path | None = None,
) -> int:
    """Boot the VM, run ``command`` (a shell line) with ``vcan0`` up; its exit status (124 on time-out)."""
    kit = kit or prepare()
    with tempfile.TemporaryDirectory(prefix="fume-vm-") as scratch:
        status = Path(scratch) / STATUS_FILE
        script = Path(scratch) / "guest.sh"
        script.write_text(guest_script(kit, command, Path.cwd(), status))
        script.chmod(0o755)
        vng = [
            _which("vng") or "vng",
            "--disable-kvm",  # KVM guests hang on these machines; TCG works
            "--force-9p",
            "--busybox",
            str(kit.busybox),
            "--run",
            str(kit.kernel_image),
            "--user",
            "root",
            "--memory",
            memory,
            "--rwdir",
            scratch,
            *(f"--rwdir={path}" for path in rwdirs),
            "--exec",
            str(script),
        ]
        # vng starts virtme-run by name: it must find the one installed beside it.
        path = os.pathsep.join([str(Path(vng[0]).parent), os.environ.get("PATH", "")])
        output = log.open("w") if log is not None else None
        try:
            # Its own session, so that a time-out stops QEMU too and not only the vng in front of it.
            vm = subprocess.Popen(
                vng,
                stdin=subprocess.DEVNULL,
                stdout=output,
                stderr=subprocess.STDOUT,
                env=dict(os.environ, PATH=path),
                start_new_session=True,
            )
            try:
                vm.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(vm.pid, signal.SIGKILL)
                vm.wait()
                return 124
        finally:
            if output is not None:
                output.close()
        return int(status.read_text()) if status.exists() else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.vcan_vm", description=__doc__)
    parser.add_argument("--prepare", action="store_true", help="only fetch and unpack into the cache")
    parser.add_argument("--install", action="store_true", help="apt-get install QEMU and kmod if missing")
    parser.add_argument("--rwdir", type=Path, action="append", default=[], help="writable in the VM")
    parser.add_argument("--memory", default=DEFAULT_MEMORY, help=f"guest memory (default {DEFAULT_MEMORY})")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds before the VM is stopped")
    parser.add_argument("--direct-if-possible", action="store_true", help="run here if this kernel has vcan")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="after --: the command to run")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    try:
        if not command and not args.prepare:
            raise InputError("command", "nothing to run (give it after --)")
        if args.prepare and host_has_vcan():
            print(f"this kernel has {INTERFACE}: no VM needed")
            return 0
        if args.install and set(HOST_PACKAGES) & set(missing_host_tools()):
            install_host_packages()
        if args.direct_if_possible and host_has_vcan():
            return subprocess.run(command).returncode
        kit = prepare()
        if args.prepare:
            print(f"kernel {kit.kernel_version} in {cache_dir()}")
            return 0
        missing = missing_host_tools()
        if missing:
            raise InputError("vm", f"missing {', '.join(missing)}")
        rwdirs = [path.resolve() for path in args.rwdir]
        return run_in_vm(shlex.join(command), rwdirs, kit, args.memory, args.timeout)
    except InputError as err:
        print(f"vcan_vm: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
