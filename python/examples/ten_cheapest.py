# Sweep the left STN of a label volume loaded with nibabel, take the ten cheapest entry
# points with pandas and save their paths as 3D Slicer curves. Run from the repository
# root (the real-anatomy data lie in ../shared/data/mni-dbs/); CI runs it.
import nibabel as nib
import numpy as np
import needleplan as npl

data = "../shared/data/mni-dbs"
img = nib.load(f"{data}/dbs_labels_2mm.nii.gz")
sulci = nib.load(f"{data}/aux_cortex_gyral_sulcal_2mm.nii.gz")
scn = npl.Scenario.from_arrays(
    np.asanyarray(img.dataobj),  # integer labels, indexed [i, j, k]
    img.affine,  # voxel -> RAS mm
    obstacles={"vessels": [3], "ventricles": [2]},
    target=4,
    side="left",
    name="stn-left-python",
    **{"entry.sulcus_mask": {"path": np.asanyarray(sulci.dataobj), "labels": [2]}},
)
sw = npl.sweep(scn)  # all cores, a progress bar; Ctrl-C stops it
df = sw.to_pandas()
best = df.nsmallest(10, "cost")
print(best[["x_mm", "y_mm", "z_mm", "method", "cost", "min_dist_vessels_mm"]])
sw.save_markups("ten_cheapest.mrk.json", best["id"])  # drag onto 3D Slicer
sw.write("output/stn-left-python")  # what `needleplan sweep` writes, report.html included
