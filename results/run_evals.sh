#!/usr/bin/env bash
# The closed-loop numbers in README.md: every table there comes from one line below.
# Held-out seeds (training used seeds >= 5). Each line writes results/<name>.{json,md}.
#   bash results/run_evals.sh [names...]      (default: all but the grid/ and val/ rows and ltm-h_teacher25)
# The grid/ rows are the 25-seed grid (900 episodes each; 0.5–3 h of both cores for a learned policy, the teacher row ~3 h).
set -euo pipefail
cd "$(dirname "$0")/.."
H=target/release/host
cargo build --release -p ltm-host
ALL="--tasks all --cameras all"
PLANAR="button-top,button-front,push,drawer-open,drawer-close,door-open,door-close,faucet-turn"
# grid/ and val*/ rows keep an episode log (results/NAME.jsonl): a stopped run resumes where it was
run() {
  local name=$1; shift; echo "== $name: $*"
  mkdir -p "results/$(dirname "$name")"
  local log=(); [[ $name == grid/* || $name == val*/* ]] && log=(--log "results/$name.jsonl")
  $H eval ${EVAL_THREADS:+--threads $EVAL_THREADS} "$@" "${log[@]}" --json "results/$name.json" --markdown "results/$name.md" --chart "results/$name.png"
}
declare -A E=(
  [expert]="--policy expert $ALL --seeds 0..2"
  [ltm-h_oracle]="--policy ltm-h --model oracle --prev-flow zero $ALL --seeds 0..2"
  [ltm-s_oracle]="--policy ltm-s --model oracle --prev-flow zero $ALL --seeds 0..2"
  [sys1-only]="--policy sys1-only $ALL --seeds 0..2"
  [ltm-h_student]="--policy ltm-h --model student $ALL --seeds 0..2"
  [ltm-s_student]="--policy ltm-s --model student $ALL --seeds 0..2"
  [ltm-h_student_prev-zero]="--policy ltm-h --model student --prev-flow zero $ALL --seeds 0..1"
  [ltm-h_student-quant]="--policy ltm-h --model student-quant $ALL --seeds 0..1"
  [ltm-h_student_1call]="--policy ltm-h --model student --steps 1 --steps-offset 750 $ALL --seeds 0..2"
  [ltm-s_student_1call]="--policy ltm-s --model student --steps 1 --steps-offset 750 $ALL --seeds 0..2"
  [ltm-h_student_4step]="--policy ltm-h --model student --steps 4 $ALL --seeds 0..2"
  [ltm-s_student_4step]="--policy ltm-s --model student --steps 4 $ALL --seeds 0..2"
  [ltm-h_student_1call_k5]="--policy ltm-h --model student --steps 1 --steps-offset 750 --k 5 $ALL --seeds 0..2"
  [ltm-h_teacher4]="--policy ltm-h --model teacher --steps 4 $ALL --seeds 0..1"
  # validation seeds 50..53 (in no training root, 144 episodes, ~15 min a learned row): choose models and
  # settings here from session 8 on, never on the grid; results/val/, not in the default list
  [val/ltm-h_student]="--policy ltm-h --model student $ALL --seeds 50..54"
  [val/ltm-s_student]="--policy ltm-s --model student $ALL --seeds 50..54"
  [val/ltm-h_motion]="--policy ltm-h --model motion $ALL --seeds 50..54"
  [val/ltm-s_motion]="--policy ltm-s --model motion $ALL --seeds 50..54"
  [val/sys1-only_nomotion]="--policy sys1-only --system1 vit-no-motion $ALL --seeds 50..54"
  [val/ltm-h_motion-quant]="--policy ltm-h --model motion-quant $ALL --seeds 50..54"
  [val/ltm-h_oracle]="--policy ltm-h --model oracle --prev-flow zero $ALL --seeds 50..54"
  [val/ltm-s_oracle]="--policy ltm-s --model oracle --prev-flow zero $ALL --seeds 50..54"
  # a second validation set (seeds 54..57, in no training root, 144 episodes) from session 22: with
  # val/ it makes 288 episodes, which separate two System 2s about 8 points apart (pair_logs.py)
  [val2/ltm-h_motion]="--policy ltm-h --model motion $ALL --seeds 54..58"
  [val2/ltm-h_oracle]="--policy ltm-h --model oracle --prev-flow zero $ALL --seeds 54..58"
  [val2/ltm-s_oracle]="--policy ltm-s --model oracle --prev-flow zero $ALL --seeds 54..58"
  [val2/ltm-s_motion]="--policy ltm-s --model motion $ALL --seeds 54..58"
  # a third (seeds 58..61, in no training root, 144 episodes) from session 30: the incumbent System 2 (9,400)
  # was chosen on val/ (door-open 10/12 there, 36 % on the grid), so val/ favours it over any candidate;
  # val2/ and val3/ were never used to pick it
  [val3/ltm-h_motion]="--policy ltm-h --model motion $ALL --seeds 58..62"
  [val3/ltm-h_oracle]="--policy ltm-h --model oracle --prev-flow zero $ALL --seeds 58..62"
  [val3/ltm-s_oracle]="--policy ltm-s --model oracle --prev-flow zero $ALL --seeds 58..62"
  [val3/ltm-s_motion]="--policy ltm-s --model motion $ALL --seeds 58..62"
  # LTM-planar (camera calibration + table plane, no depth or segmentation) on the tasks that need no depth
  [val/ltm-planar_oracle]="--policy ltm-planar --model oracle --prev-flow zero --tasks $PLANAR --cameras all --seeds 50..54"
  [val/ltm-planar_motion]="--policy ltm-planar --model motion --tasks $PLANAR --cameras all --seeds 50..54"
  # the 25-seed grid (seeds 100..124: never in any training root); results/grid/, not in the default list
  [grid/expert]="--policy expert $ALL --seeds 100..125"
  [grid/ltm-h_oracle]="--policy ltm-h --model oracle --prev-flow zero $ALL --seeds 100..125"
  [grid/ltm-h_student]="--policy ltm-h --model student $ALL --seeds 100..125"
  [grid/ltm-h_motion]="--policy ltm-h --model motion $ALL --seeds 100..125"
  # grid/ltm-{h,s}_motion_s2-12400 are grid/ltm-{h,s}_motion with session 39's fast System 2 (12,400 iterations, the
  # first on the core's flow as previous motion: `git show 9df599e:models/trained/system2_motion64.onnx`), and
  # grid/ltm-{h,s}_motion_s2-9400 with the one of sessions 13-38 (9,400 iterations on the exact previous motion:
  # `git show e345e26:models/trained/system2_motion64.onnx`); every other *_motion* row below that is not rerun since
  # session 39 (radius4, no-release, vit-*) ran with 9,400 too (their logs' headers name its sha)
  # grid/ltm-h_{motion,oracle}_no-release are the same two LTM-H rows from before the release rule (session 32),
  # grid/ltm-h_{motion,oracle}_radius4 from before the grasp radius went from 4 to 7 cm (session 33; seeds 105-124
  # of the 7 tasks without a free body carried over from them, seeds 100-104 replayed: the same 105 episodes; the
  # five tasks with a free body played again for the close over a grasp point, commit 95c9abc has the rows at 7 cm
  # without it: the same 468 and 809 solved, 1 vs 1 episodes differ with the fast System 2),
  # with the same models (the shas in their logs' headers)
  [grid/ltm-s_student]="--policy ltm-s --model student $ALL --seeds 100..125"
  # LTM-S with the default System 1 (the narrower ViT-T, manifest variant vit-small, since session 35); every row's
  # log header names the System-1 file and its sha256. grid/ltm-s_*_vit-small-s38 are the same rows of session 38's
  # candidate, not shipped (`git show 076ad1d:models/trained/system1_vit64_small.onnx`), grid/ltm-s_*_vit-small-s34
  # of session 34's (`git show bbac5c2:models/trained/system1_vit64_small.onnx`, the default of session 35), grid/ltm-s_*_vit-small-s30 of session 30's
  # (`git show 4270a76:models/trained/system1_vit64_small.onnx`; session 28's rows: `git show
  # 4270a76:results/grid/ltm-s_oracle_vit-small-s28.md`); grid/ltm-s_oracle_vit-prev is the same row of the ViT-T
  # shipped until session 18 (`git show bdf1f0e:models/trained/system1_vit64.onnx`)
  [grid/ltm-s_oracle]="--policy ltm-s --model oracle --prev-flow zero $ALL --seeds 100..125"
  [grid/ltm-s_motion]="--policy ltm-s --model motion $ALL --seeds 100..125"
  # the wide ViT-T (width 192, 6 layers, session 26; the default until session 34), manifest variant vit
  [grid/ltm-s_oracle_vit-wide]="--policy ltm-s --system1 vit --model oracle --prev-flow zero $ALL --seeds 100..125"
  [grid/ltm-s_motion_vit-wide]="--policy ltm-s --system1 vit --model motion $ALL --seeds 100..125"
  [grid/ltm-planar_oracle]="--policy ltm-planar --model oracle --prev-flow zero --tasks $PLANAR --cameras all --seeds 100..125"
  [grid/ltm-planar_motion]="--policy ltm-planar --model motion --tasks $PLANAR --cameras all --seeds 100..125"
  [grid/sys1-only]="--policy sys1-only $ALL --seeds 100..125"
  # the paper's System-1-only baseline: a ViT-T trained with zero motion (grid/sys1-only feeds zero motion to one trained with it)
  [grid/sys1-only_nomotion]="--policy sys1-only --system1 vit-no-motion $ALL --seeds 100..125"
  [grid/ltm-h_student_prev-zero]="--policy ltm-h --model student --prev-flow zero $ALL --seeds 100..125"
  [grid/ltm-h_student-quant]="--policy ltm-h --model student-quant $ALL --seeds 100..125"
  [grid/ltm-h_teacher4]="--policy ltm-h --model teacher --steps 4 $ALL --seeds 100..125"
  # the 25-step teacher (~2 s a forecast), not in the default list; its only result is the session-2 teacher's, results/session2/
  [ltm-h_teacher25]="--policy ltm-h --model teacher --steps 25 --tasks button-top,drawer-close,pick-blue,door-close --cameras top --seeds 0..2"
)
names=("$@")
[ ${#names[@]} -eq 0 ] && names=(expert ltm-h_oracle ltm-s_oracle sys1-only ltm-h_student ltm-s_student ltm-h_student_prev-zero ltm-h_student-quant ltm-h_student_1call ltm-s_student_1call ltm-h_student_4step ltm-s_student_4step ltm-h_student_1call_k5 ltm-h_teacher4)
for n in "${names[@]}"; do
  [[ -v "E[$n]" ]] || { echo "run_evals.sh: no row named '$n'; rows: $(printf '%s\n' "${!E[@]}" | sort | tr '\n' ' ')" >&2; exit 2; }
done
for n in "${names[@]}"; do
  # shellcheck disable=SC2086
  run "$n" ${E[$n]}
done
