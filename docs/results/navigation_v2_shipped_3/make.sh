#!/usr/bin/env bash
# Table III of the policies shipped since 2026-12-25 (night): PSL's cases from
# navigation_v2_shipped/ and navigation_v2_square/ (+fp), PSAP's from navigation_v2_sup6000/
# (the longer supervised phase), TSP's from navigation_v2_dagger/ (the same phase with DAgger's
# roll-in). Rebuilds table3.md beside this file.
set -euo pipefail
cd "$(dirname "$0")/.."
S=navigation_v2_square; O=navigation_v2_shipped; N=navigation_v2_sup6000; G=navigation_v2_dagger
args=()
for s in intra inter population; do
  args+=(--view "psl@$s=$O/${s}_psl,$S/${s}_psl")
  P=$N/psap_asr_heading_x49_c_sup6000_6000_$s; args+=(--view "psap@$s=$P,${P}_fp")
  T=$G/tsp_asr_heading_x49_c_sup6000_dag0.5_6000_$s
  if [ -d "${T}_fp" ]; then args+=(--view "tsp@$s=$T,${T}_fp"); else args+=(--view "tsp@$s=$T"); fi
done
{
  echo "# Table III on v2, the policies shipped since 2026-12-25, night (models/rl_policy/v2/)"
  echo
  echo "PSL: \`psl_asr_heading\` update 10 000 (unchanged); PSAP: \`psap_asr_heading_x49_c_sup6000\` 6 000"
  echo "(unchanged); TSP: \`tsp_asr_heading_x49_c_sup6000_dag0.5\` 6 000 (DAgger's roll-in). 96 cases per view"
  echo "and setting (intra and inter 8 volumes × 12 starts, population 24 subjects × 4), one command per"
  echo "view and setting:"
  echo
  cat table3_commands.md  # the evaluate commands, shared by every Table III folder
  echo
  echo "Built by \`make.sh\` beside this file with \`docs/results/table3.py\` from the cases of"
  echo "\`navigation_v2_shipped/\` and \`navigation_v2_square/\` (PSL), \`navigation_v2_sup6000/\` (PSAP) and"
  echo "\`navigation_v2_dagger/\` (TSP). The averages are over the three views; their SE is the three SEs"
  echo "combined (√Σ SE² / 3); × random is each view's mean over the random policy's on the same starts, averaged."
  echo
  python3 table3.py . "${args[@]}"
} > navigation_v2_shipped_3/table3.md
