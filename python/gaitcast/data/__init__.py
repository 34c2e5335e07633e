"""Gait data: recordings and datasets, loaders, the synthetic generator, labels, windows and masks.

    from gaitcast.data import load_dataset, gait_labels, window_starts, WindowSpec
    ds = load_dataset("data/")              # native folder, UCI file/folder, CSV or C3D
    lab = gait_labels(ds[0])                # G, mu, sigma, phase on the EMG timeline
"""
from gaitcast.data.labels import GaitLabels, angle_on_emg_timeline, decouple, detect_gait_cycles, gait_labels
from gaitcast.data.loaders import FORMATS, load_dataset
from gaitcast.data.masks import activation_filter, detect_activation, mask_slice, principal_mask, subject_mask
from gaitcast.data.native import save_dataset
from gaitcast.data.recording import DEFAULT_CHANNELS, MUSCLES, Dataset, Recording
from gaitcast.data.windows import Windows, WindowSpec, make_windows, window_starts, window_view

__all__ = [
    "Recording", "Dataset", "MUSCLES", "DEFAULT_CHANNELS", "load_dataset", "save_dataset", "FORMATS",
    "GaitLabels", "angle_on_emg_timeline", "detect_gait_cycles", "decouple", "gait_labels",
    "WindowSpec", "window_starts", "window_view", "make_windows", "Windows",
    "detect_activation", "principal_mask", "mask_slice", "activation_filter", "subject_mask",
]
