"""The paper's figures from one place: Feng, Casas & Shapiro's Figs. 3–9 and the model's pictures.

- :mod:`.stages` — one synthetic scan through the pipeline, with its truth
  (:func:`prepare_paper_stages`, :class:`PaperStages`) and the figures' settings;
- :mod:`.numbers` — each figure's numbers, computed without drawing (``figN_numbers`` →
  :class:`Measured`: the JSON-ready numbers and the arrays the picture shows);
- :mod:`.draw` — the drawing, from those (one view table: :func:`scapekit.viz.render.view_basis`);
- :mod:`.figures` — measure then draw, per figure, and :func:`write_paper_figures`
  (``scapekit figures``);
- :mod:`.model_pictures` — the model stage's pictures (``scapekit model`` / ``demo``).
"""

from ..pipeline import WEIGHT_METHODS as WEIGHT_METHODS
from .figures import PAPER_FIGURES as PAPER_FIGURES
from .figures import fig3_skeleton_morphing as fig3_skeleton_morphing
from .figures import fig4_skeleton_transfer as fig4_skeleton_transfer
from .figures import fig5_reshape_single as fig5_reshape_single
from .figures import fig6_weight_interpolation as fig6_weight_interpolation
from .figures import fig7_reshape_combined as fig7_reshape_combined
from .figures import fig8_posing_artefacts as fig8_posing_artefacts
from .figures import fig9_walk_stride as fig9_walk_stride
from .figures import write_paper_figures as write_paper_figures
from .model_pictures import database_picture as database_picture
from .model_pictures import morphing_picture as morphing_picture
from .model_pictures import variance_picture as variance_picture
from .model_pictures import write_model_pictures as write_model_pictures
from .numbers import Measured as Measured
from .numbers import fig3_numbers as fig3_numbers
from .numbers import fig4_numbers as fig4_numbers
from .numbers import fig6_numbers as fig6_numbers
from .numbers import fig8_numbers as fig8_numbers
from .numbers import fig9_numbers as fig9_numbers
from .numbers import reshape_numbers as reshape_numbers
from .numbers import reshape_variants as reshape_variants
from .numbers import weight_errors as weight_errors
from .stages import COMBINED_CHANGES as COMBINED_CHANGES
from .stages import LEG_CHANGES as LEG_CHANGES
from .stages import SCAN_SEED as SCAN_SEED
from .stages import SINGLE_CHANGES as SINGLE_CHANGES
from .stages import TEST_POSES as TEST_POSES
from .stages import PaperStages as PaperStages
from .stages import prepare_paper_stages as prepare_paper_stages
