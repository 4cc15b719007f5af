#!/bin/sh
# Run on the GPU machine from the bundle (jobscripts/gpu_bundle.sh): the device the OpenMP
# runtime sees, then the offload kernels against the scalar reference on it (tests/offload).
# The engine does not launch offload/'s loops yet, so there is no end-to-end device run to time.
here="$(cd "$(dirname "$0")" && pwd)"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null || echo "gpu_check: no nvidia-smi"
"$here/run" banyan --version
echo "gpu_check: kernel tests (offload/ against the scalar reference)"
time "$here/run" test_offload --log_level=message --report_level=short
