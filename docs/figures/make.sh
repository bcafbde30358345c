#!/usr/bin/env bash
# Regenerates every figure in docs/figures/ with the command that makes it (each
# figure's caption in the docs names that command). From the repository's root:
#
#   docs/figures/make.sh          # builds the release binaries it needs, then runs them
#
# The runs go to runs/figures/ (or $WAVECHAIN_FIGURES_RUNS); only the PNGs are copied.
set -euo pipefail
cd "$(dirname "$0")/../.."
runs="${WAVECHAIN_FIGURES_RUNS:-runs/figures}"
dest=docs/figures

cargo build --release -p wavechain -p wavechain-custom-law
wavechain=target/release/wavechain
custom_law=target/release/custom-law

# The paper's evidence through the simulator (the same trajectories as the runtime):
# Fig. 1 and the largest error over the chain against time.
"$wavechain" paper --in-process --out "$runs/paper"
cp "$runs/paper/fig1_trajectories.png" "$runs/paper/max_error.png" "$dest/"

# The knot forming: the animated chain.png of a run directory; its error_log.png is the
# paper's law in the custom-law comparison.
"$wavechain" simulate --preset knot --out "$runs/knot" --plots
cp "$runs/knot/chain.png" "$dest/chain-knot.png"
cp "$runs/knot/error_log.png" "$dest/custom_law_paper_error_log.png"

# Laws of one's own on the paper's knot (examples/custom-law), on the paper's plan.
for law in saturated damped; do
    "$custom_law" simulate "examples/custom-law/scenarios/knot-$law.toml" --refine none \
        --out "$runs/law-$law" --plots
    cp "$runs/law-$law/error_log.png" "$dest/custom_law_${law}_error_log.png"
done

echo "docs/figures/: $(cd "$dest" && ls ./*.png | tr '\n' ' ')"
