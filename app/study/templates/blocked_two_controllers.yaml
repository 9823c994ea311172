# A blocked study of the paper's two controllers: racelab serve --protocol THIS_FILE
# (every key is described in app/study/README.md)
name: Blocking study, blocked order
controllers: [conventional, mixed]
order: blocked            # or alternating
counterbalancing: williams
trials_per_controller: 10
blocks_per_controller: 1  # 1: AAAA BBBB; 2: AA BB AA BB
practice: 2               # at the start of every block
instructions:
  start: |
    # Welcome

    You will race a robot in **{blocks} blocks** of races: {measured} races count, and
    {practice} are for practice. The robot ahead of you tries to stay ahead; try to overtake it
    without touching it.
  before_block: |
    ## Block {block} of {blocks}

    This block has {trials} races; the first {practice} are practice. The robot may drive
    differently from the last block.
  end: |
    ## That was the last race

    Thank you for taking part.
primary_outcome: blocking   # or clean
primary_comparison: [conventional, mixed]
analysis: wilcoxon_signed_rank
alpha: 0.05
exclusions:
  max_stale_share: 0.05
pilots: excluded
self_registration:
  enabled: false
  study_code: blocking-2026
  cap: 40
