#!/usr/bin/env bash
# Builds the offload variant (BANYAN_OFFLOAD=nvptx, in build-offload/) and gathers a
# self-contained bundle for a GPU machine that has a driver but no Debian packages and no
# network: gpu_bundle/ (ignored by git) with the programs, every shared library ldd lists
# outside glibc, libgomp's nvptx plugin (libgomp loads it with dlopen, so ldd does not list it;
# it needs the machine's libcuda), the scenes, jobscripts/gpu_check.sh and a launcher `run`
# that sets LD_LIBRARY_PATH. Refuses a bundle of 60 MiB or more.
#   jobscripts/gpu_bundle.sh            then, on the GPU machine: gpu_bundle/gpu_check.sh
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$here/build-offload"
BANYAN_OFFLOAD=nvptx BANYAN_BUILD_DIR="$build" bash "$here/jobscripts/setup.sh" banyan test_offload test_offload_end_to_end
out="$here/gpu_bundle"
rm -rf "$out"
mkdir -p "$out/bin" "$out/lib"
cp "$build/bin/banyan" "$build/bin/test_offload" "$build/bin/test_offload_end_to_end" "$out/bin/"
for exe in "$out"/bin/*; do
  ldd "$exe" | awk '/=> \// {print $3}' | while read -r lib; do
    case "$(basename "$lib")" in
      libc.so.*|libm.so.*|libpthread.so.*|libdl.so.*|librt.so.*|ld-linux*|libresolv.so.*) ;;  # glibc: the machine's own
      *) cp -L -n "$lib" "$out/lib/" ;;
    esac
  done
done
plugin="$(ls /usr/lib/*/libgomp-plugin-nvptx.so.1 | head -1)"
cp -L "$plugin" "$out/lib/"
cp -r "$here/inputs" "$out/inputs"
cp "$here/jobscripts/gpu_check.sh" "$out/gpu_check.sh"
cat > "$out/run" <<'LAUNCH'
#!/bin/sh
# gpu_bundle/run PROGRAM ARGS...: a program of the bundle with the bundle's libraries.
here="$(cd "$(dirname "$0")" && pwd)"
prog="$1"
shift
# The test programs read the scenes from here and write under TMPDIR.
BANYAN_SOURCE_DIR="$here" BANYAN_TEST_SCRATCH="${BANYAN_TEST_SCRATCH:-${TMPDIR:-/tmp}}" \
  LD_LIBRARY_PATH="$here/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" exec "$here/bin/$prog" "$@"
LAUNCH
chmod +x "$out/run" "$out/gpu_check.sh"
size_kib="$(du -sk "$out" | cut -f1)"
echo "gpu_bundle: $out, $((size_kib / 1024)) MiB"
if [ "$size_kib" -ge $((60 * 1024)) ]; then
  echo "gpu_bundle: the bundle is $((size_kib / 1024)) MiB, over the 60 MiB a device session carries" >&2
  exit 1
fi
