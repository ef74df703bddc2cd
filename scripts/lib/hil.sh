# Sourced by bench-deploy.sh and deploy-vs-rollout.sh: builds the `tripod` binary of
# TRIPOD_PROFILE (default release) as $bin, makes a scratch folder $tmp removed at exit, and
# starts and stops the hardware-in-the-loop robot on a pty.
profile="${TRIPOD_PROFILE:-release}"
cargo build --profile "$profile" -q --bin tripod
bin="target/$profile/tripod"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

# start_hil ARGS...: `tripod hil ARGS` in the background (stderr in $tmp/hil.err); sets $hil
# to its pid and $port to its pty once it has said where that is.
start_hil() {
    rm -f "$tmp/pty"
    "$bin" hil "$@" --path-file "$tmp/pty" >/dev/null 2>"$tmp/hil.err" &
    hil=$!
    for _ in $(seq 100); do [ -s "$tmp/pty" ] && break; sleep 0.05; done
    port="$(cat "$tmp/pty" 2>/dev/null || true)"
}

# stop_hil: Ctrl-C to the robot, which prints its summary to $tmp/hil.err as it exits.
stop_hil() {
    kill -INT "$hil"
    wait "$hil" || true
}
