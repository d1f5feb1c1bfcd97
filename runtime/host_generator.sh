# Sourced by run_aarch64_tests.sh and run_sanitizer_tests.sh: sets GEN to a host nmpcgen binary.
# Order: $NMPCGEN, the checkout's build/ folder, else one built in $W/host. Needs ROOT, W, JOBS and say().
GEN=${NMPCGEN:-}
if [ -z "$GEN" ] && [ -x "$ROOT/build/generator/nmpcgen" ]; then GEN=$ROOT/build/generator/nmpcgen; fi
if [ -z "$GEN" ]; then
  say "building the host generator in $W/host"
  cmake -S "$ROOT" -B "$W/host" -DCMAKE_BUILD_TYPE=Release -DNMPCGEN_BUILD_TESTS=OFF -DNMPCGEN_BUILD_EXAMPLES=OFF >/dev/null
  cmake --build "$W/host" --target nmpcgen -j"$JOBS" >/dev/null
  GEN=$W/host/generator/nmpcgen
fi
