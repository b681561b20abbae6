# Sourced by the recipes that start jobs in the background. A bare `wait` returns 0 whatever its jobs returned, so a
# failed demonstration build would only surface later, at the merge, as a missing dataset.
wait_jobs() {  # [LOG...]: wait for every background job of this shell; if any failed, stop the caller, naming LOG...
  local pid failed=0
  for pid in $(jobs -p); do wait "$pid" || failed=$((failed + 1)); done
  [ "$failed" = 0 ] || { echo "$failed background job(s) failed; their logs: $*" >&2; exit 1; }
}
