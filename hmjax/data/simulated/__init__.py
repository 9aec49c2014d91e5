"""The SIMULATED IEMOCAP-shaped demo corpus: synthetic speech, simulated head motion.

IEMOCAP cannot ship, so hmjax generates its own default data. Everything in it is
SIMULATED: the "natural" speech is espeak-ng speech and the head motion comes from the
stochastic model of :mod:`hmjax.data.simulated.headmodel`, driven by the Praat prosody
(:func:`hmjax.data.features.prosody`) measured on that speech.

::

    demo = generate_demo_corpus("demo/", minutes=30, seed=0)   # + demo/parallel/
    print(demo.summary())         # sizes, head statistics, coupling numbers
    corpus = hmjax.data.corpus.load_folder("demo/")

Modules, in the order the data flows: :mod:`~hmjax.data.simulated.grammar` (sentences),
:mod:`~hmjax.data.simulated.headmodel` (head motion from prosody),
:mod:`~hmjax.data.simulated.recipe`
(the 10 actors, the emotions, the seeded plan), :mod:`~hmjax.data.simulated.ssml` (emotion,
emphasis and pauses as SSML), :mod:`~hmjax.data.simulated.utterance` (one utterance's files),
:mod:`~hmjax.data.simulated.folder` (manifest, README, refusing a foreign corpus),
:mod:`~hmjax.data.simulated.coupling` (turn-level CCA against mismatched pairs) and
:mod:`~hmjax.data.simulated.generate` (the whole corpus). The command line is
``hmjax corpus demo`` (:mod:`hmjax.cli.simulated`).

Shape (IEMOCAP's): 5 sessions x (one female, one male) = 10 speakers ``Sim01F`` ...
``Sim05M``, each an espeak-ng voice variant with its own pitch level, pitch range and rate;
utterances of 1-8 s; emotions ``neu``/``hap``/``ang``/``sad`` realised by SSML prosody
(pitch level and range, rate, volume); 1-3 emphasised words (louder, higher, slower) and
phrase breaks (pauses) at random; a low room-noise floor (never digital silence). Text comes
from the project's own grammar; words and their times come from the synthesiser's events
(TextGrid tier ``words``).

Folder layout (the one :func:`hmjax.data.corpus.load_folder` reads)::

    DIR/NAME.wav NAME.headpose.csv NAME.TextGrid NAME.txt   per utterance
    DIR/speakers.csv                                         name,speaker,session,gender,emotion
    DIR/hmjax_demo_corpus.json   manifest: "simulated": true, settings, speakers, utterances,
                                 failures, head statistics, coupling numbers
    DIR/README_SIMULATED.txt
    DIR/parallel/                the time-aligned TTS parallel corpus (build_parallel_corpus)

Generation is deterministic for a seed: utterance ``k`` draws from
``numpy.random.default_rng([seed, k])``, whatever process builds it.
"""

from hmjax.data.simulated.coupling import CouplingStats, turn_coupling
from hmjax.data.simulated.folder import FORMAT, LABEL, MANIFEST
from hmjax.data.simulated.generate import (
    DEFAULT_PARALLEL_VOICES,
    DemoCorpus,
    check_voice,
    generate_demo_corpus,
)
from hmjax.data.simulated.headmodel import HeadStyle, simulate_head
from hmjax.data.simulated.recipe import EMOTIONS, SPEAKERS, DemoCorpusError, plan
from hmjax.data.simulated.utterance import generate_utterance

__all__ = [
    "DEFAULT_PARALLEL_VOICES",
    "EMOTIONS",
    "FORMAT",
    "LABEL",
    "MANIFEST",
    "SPEAKERS",
    "CouplingStats",
    "DemoCorpus",
    "DemoCorpusError",
    "HeadStyle",
    "check_voice",
    "generate_demo_corpus",
    "generate_utterance",
    "plan",
    "simulate_head",
    "turn_coupling",
]
