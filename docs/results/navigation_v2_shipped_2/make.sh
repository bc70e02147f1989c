#!/usr/bin/env bash
# Table III of the policies shipped since 2026-12-25 (later): PSL's cases from
# navigation_v2_shipped/ and navigation_v2_square/ (+fp), PSAP's and TSP's from
# navigation_v2_sup6000/ (the longer supervised phase). Rebuilds table3.md beside this file.
set -euo pipefail
cd "$(dirname "$0")/.."
S=navigation_v2_square; O=navigation_v2_shipped; N=navigation_v2_sup6000
args=()
for s in intra inter population; do
  args+=(--view "psl@$s=$O/${s}_psl,$S/${s}_psl")
  P=$N/psap_asr_heading_x49_c_sup6000_6000_$s; args+=(--view "psap@$s=$P,${P}_fp")
  args+=(--view "tsp@$s=$N/tsp_asr_heading_x49_c_sup6000_5000_$s")
done
{
  echo "# Table III on v2, the policies shipped since 2026-12-25 (models/rl_policy/v2/)"
  echo
  echo "PSL: \`psl_asr_heading\` update 10 000 (unchanged); PSAP: \`psap_asr_heading_x49_c_sup6000\` 6 000;"
  echo "TSP: \`tsp_asr_heading_x49_c_sup6000\` 5 000. 96 cases per view and setting (intra and inter 8"
  echo "volumes × 12 starts, population 24 subjects × 4), one command per view and setting:"
  echo
  cat table3_commands.md  # the evaluate commands, shared by every Table III folder
  echo
  echo "Built by \`make.sh\` beside this file with \`docs/results/table3.py\` from the cases of"
  echo "\`navigation_v2_shipped/\` and \`navigation_v2_square/\` (PSL) and \`navigation_v2_sup6000/\` (PSAP, TSP)."
  echo "The averages are over the three views; their SE is the three SEs combined (√Σ SE² / 3);"
  echo "× random is each view's mean over the random policy's on the same starts, averaged."
  echo
  python3 table3.py . "${args[@]}"
} > navigation_v2_shipped_2/table3.md
