/* Images in and out: PNG through libpng (8 and 16 bit, every colour type,
 * iCCP kept) and JPEG through libjpeg-turbo (8 bit grey or RGB, APP2 ICC
 * profile kept). Headers are checked against the pixel limit before any
 * pixel is decoded. */
#include "core/internal.h"

#include <errno.h>
#include <setjmp.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

/* jpeglib.h needs FILE declared first. */
#include <jpeglib.h>
#include <png.h>

static size_t sample_bytes(const cb_image *img)
{
    return img->depth == 16 ? 2 : 1;
}

/* ---- PNG ---------------------------------------------------------------- */

typedef struct png_io {
    jmp_buf jb;
    char msg[200];
    const unsigned char *data;
    size_t size, pos;
    unsigned char *out; /* writer */
    size_t out_len, out_cap;
    int oom;
} png_io;

static void png_error_fn(png_structp png, png_const_charp msg)
{
    png_io *io = png_get_error_ptr(png);
    snprintf(io->msg, sizeof io->msg, "%s", msg);
    longjmp(io->jb, 1);
}

static void png_warn_fn(png_structp png, png_const_charp msg)
{
    (void)png, (void)msg;
}

static void png_read_fn(png_structp png, png_bytep dst, size_t len)
{
    png_io *io = png_get_io_ptr(png);
    if (len > io->size - io->pos) png_error(png, "file ends early (truncated)");
    memcpy(dst, io->data + io->pos, len);
    io->pos += len;
}

static int little_endian(void)
{
    uint16_t one = 1;
    return *(unsigned char *)&one == 1;
}

static cb_result read_png(const void *data, size_t size, const char *name, size_t max_pixels,
                          cb_image *out, cb_error *err)
{
    png_io io = {.data = data, .size = size};
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, png_error_fn,
                                             png_warn_fn);
    if (!png) return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
    png_infop info = png_create_info_struct(png);
    unsigned char *volatile pixels = NULL;
    png_bytep *volatile rows = NULL;
    cb_result volatile code = CB_ERR_PARSE;
    if (!info) {
        png_destroy_read_struct(&png, NULL, NULL);
        return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
    }
    if (setjmp(io.jb)) {
        png_destroy_read_struct(&png, &info, NULL);
        free(pixels);
        free(rows);
        cb_image_free(out);
        if (code == CB_ERR_LIMIT) return CB_ERR_LIMIT;
        if (code == CB_ERR_NOMEM)
            return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
        return cbi_fail(err, CB_ERR_PARSE, name, 0, (long long)io.pos, "PNG: %s", io.msg);
    }
    png_set_read_fn(png, &io, png_read_fn);
    /* libpng's own limit is 1e6 per side; ours is on the product. */
    png_set_user_limits(png, 0x7fffffff, 0x7fffffff);
    png_read_info(png, info);
    png_uint_32 w = png_get_image_width(png, info), h = png_get_image_height(png, info);
    if ((double)w * (double)h > (double)max_pixels) {
        code = CB_ERR_LIMIT;
        cbi_fail(err, CB_ERR_LIMIT, name, 0, -1,
                 "PNG of %u x %u pixels is above the limit of %zu pixels (--max-pixels)",
                 (unsigned)w, (unsigned)h, max_pixels);
        longjmp(io.jb, 1);
    }
    int ct = png_get_color_type(png, info), bd = png_get_bit_depth(png, info);
    if (ct == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
    if (ct == PNG_COLOR_TYPE_GRAY && bd < 8) png_set_expand_gray_1_2_4_to_8(png);
    if (png_get_valid(png, info, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png);
    if (bd == 16 && little_endian()) png_set_swap(png);
    png_set_interlace_handling(png);
    png_read_update_info(png, info);
    out->width = w;
    out->height = h;
    out->channels = png_get_channels(png, info);
    out->depth = png_get_bit_depth(png, info) == 16 ? 16 : 8;
    png_charp pname;
    int comp;
    png_bytep prof;
    png_uint_32 plen;
    if (png_get_iCCP(png, info, &pname, &comp, &prof, &plen) && plen) {
        out->icc = malloc(plen);
        out->icc_name = strdup(pname);
        if (!out->icc || !out->icc_name) {
            code = CB_ERR_NOMEM;
            png_error(png, "out of memory");
        }
        memcpy(out->icc, prof, plen);
        out->icc_size = plen;
    }
    size_t rb = png_get_rowbytes(png, info);
    if (rb != w * (size_t)out->channels * sample_bytes(out))
        png_error(png, "unexpected row size");
    pixels = cbi_alloc_array(h, rb);
    rows = cbi_alloc_array(h, sizeof *rows);
    if (!pixels || !rows) {
        code = CB_ERR_NOMEM;
        png_error(png, "out of memory");
    }
    for (size_t y = 0; y < h; y++) rows[y] = pixels + y * rb;
    png_read_image(png, rows);
    png_read_end(png, NULL);
    png_destroy_read_struct(&png, &info, NULL);
    free(rows);
    out->pixels = pixels;
    return CB_OK;
}

static void png_write_fn(png_structp png, png_bytep src, size_t len)
{
    png_io *io = png_get_io_ptr(png);
    if (len > io->out_cap - io->out_len) {
        size_t cap = io->out_cap ? io->out_cap : 1 << 16;
        while (cap - io->out_len < len) cap *= 2;
        unsigned char *n = realloc(io->out, cap);
        if (!n) {
            io->oom = 1;
            png_error(png, "out of memory");
        }
        io->out = n;
        io->out_cap = cap;
    }
    memcpy(io->out + io->out_len, src, len);
    io->out_len += len;
}

static void png_flush_fn(png_structp png)
{
    (void)png;
}

cb_result cb_image_write_png_memory(const cb_image *img, void **data, size_t *size,
                                    cb_error *err)
{
    *data = NULL;
    *size = 0;
    if (img->channels < 1 || img->channels > 4 || (img->depth != 8 && img->depth != 16) ||
        !img->width || !img->height || img->width > 0x7fffffff || img->height > 0x7fffffff)
        return cbi_err(err, CB_ERR_INVALID, "PNG: unsupported image (%d channels, %d bit)",
                       img->channels, img->depth);
    png_io io = {0};
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &io, png_error_fn,
                                              png_warn_fn);
    if (!png) return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    png_infop info = png_create_info_struct(png);
    png_bytep *volatile rows = NULL;
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    }
    if (setjmp(io.jb)) {
        png_destroy_write_struct(&png, &info);
        free(rows);
        free(io.out);
        return cbi_err(err, io.oom ? CB_ERR_NOMEM : CB_ERR_INTERNAL, "PNG: %s", io.msg);
    }
    static const int types[5] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA,
                                 PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_RGB_ALPHA};
    png_set_write_fn(png, &io, png_write_fn, png_flush_fn);
    /* A profile libpng finds inconsistent with the image is dropped with a
     * warning rather than failing the write. */
    png_set_benign_errors(png, 1);
    png_set_compression_level(png, 3);
    png_set_IHDR(png, info, (png_uint_32)img->width, (png_uint_32)img->height, img->depth,
                 types[img->channels], PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    if (img->icc && img->icc_size)
        png_set_iCCP(png, info, img->icc_name ? img->icc_name : "ICC profile",
                     PNG_COMPRESSION_TYPE_BASE, img->icc, (png_uint_32)img->icc_size);
    png_write_info(png, info);
    if (img->depth == 16 && little_endian()) png_set_swap(png);
    size_t rb = img->width * (size_t)img->channels * sample_bytes(img);
    rows = cbi_alloc_array(img->height, sizeof *rows);
    if (!rows) {
        io.oom = 1;
        png_error(png, "out of memory");
    }
    for (size_t y = 0; y < img->height; y++) rows[y] = (unsigned char *)img->pixels + y * rb;
    png_write_image(png, rows);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(rows);
    *data = io.out;
    *size = io.out_len;
    return CB_OK;
}

/* ---- JPEG --------------------------------------------------------------- */

typedef struct jpeg_err {
    struct jpeg_error_mgr pub;
    jmp_buf jb;
} jpeg_err;

static void jpeg_exit_fn(j_common_ptr c)
{
    jpeg_err *e = (jpeg_err *)c->err;
    longjmp(e->jb, 1);
}

static void jpeg_quiet_fn(j_common_ptr c, int level)
{
    (void)c, (void)level;
}

static cb_result read_jpeg(const void *data, size_t size, const char *name, size_t max_pixels,
                           cb_image *out, cb_error *err)
{
    struct jpeg_decompress_struct cinfo;
    jpeg_err je;
    unsigned char *volatile pixels = NULL;
    cb_result volatile code = CB_ERR_PARSE;
    cinfo.err = jpeg_std_error(&je.pub);
    je.pub.error_exit = jpeg_exit_fn;
    je.pub.emit_message = jpeg_quiet_fn;
    if (setjmp(je.jb)) {
        char msg[JMSG_LENGTH_MAX] = "";
        if (code == CB_ERR_PARSE) je.pub.format_message((j_common_ptr)&cinfo, msg);
        jpeg_destroy_decompress(&cinfo);
        free(pixels);
        cb_image_free(out);
        if (code != CB_ERR_PARSE) return code;
        return cbi_fail(err, CB_ERR_PARSE, name, 0, -1, "JPEG: %s", msg);
    }
    jpeg_create_decompress(&cinfo);
    jpeg_mem_src(&cinfo, data, (unsigned long)size);
    jpeg_save_markers(&cinfo, JPEG_APP0 + 2, 0xFFFF);
    jpeg_read_header(&cinfo, TRUE);
    if ((double)cinfo.image_width * (double)cinfo.image_height > (double)max_pixels) {
        code = cbi_fail(err, CB_ERR_LIMIT, name, 0, -1,
                        "JPEG of %u x %u pixels is above the limit of %zu pixels "
                        "(--max-pixels)",
                        cinfo.image_width, cinfo.image_height, max_pixels);
        longjmp(je.jb, 1);
    }
    if (cinfo.jpeg_color_space == JCS_CMYK || cinfo.jpeg_color_space == JCS_YCCK) {
        code = cbi_fail(err, CB_ERR_FORMAT, name, 0, -1, "JPEG: CMYK images are not supported");
        longjmp(je.jb, 1);
    }
    cinfo.out_color_space = cinfo.num_components == 1 ? JCS_GRAYSCALE : JCS_RGB;
    JOCTET *icc = NULL;
    unsigned int icc_len = 0;
    if (jpeg_read_icc_profile(&cinfo, &icc, &icc_len) && icc_len) {
        out->icc = icc;
        out->icc_size = icc_len;
    }
    jpeg_start_decompress(&cinfo);
    out->width = cinfo.output_width;
    out->height = cinfo.output_height;
    out->channels = cinfo.output_components;
    out->depth = 8;
    size_t rb = out->width * (size_t)out->channels;
    pixels = cbi_alloc_array(out->height, rb);
    if (!pixels) {
        code = cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
        longjmp(je.jb, 1);
    }
    while (cinfo.output_scanline < cinfo.output_height) {
        JSAMPROW row = pixels + (size_t)cinfo.output_scanline * rb;
        jpeg_read_scanlines(&cinfo, &row, 1);
    }
    if (je.pub.num_warnings) {
        /* A damaged stream decodes with warnings (grey fill): refuse it. */
        je.pub.msg_code = je.pub.last_jpeg_message;
        code = CB_ERR_PARSE;
        longjmp(je.jb, 1);
    }
    jpeg_finish_decompress(&cinfo);
    jpeg_destroy_decompress(&cinfo);
    out->pixels = pixels;
    return CB_OK;
}

static cb_result write_jpeg(const cb_image *img, void **data, size_t *size, cb_error *err)
{
    if (img->depth != 8)
        return cbi_err(err, CB_ERR_UNSUPPORTED,
                       "JPEG holds 8-bit samples only: write a 16-bit image as PNG");
    struct jpeg_compress_struct cinfo;
    jpeg_err je;
    unsigned char *volatile row = NULL;
    unsigned char *mem = NULL;
    unsigned long mlen = 0;
    cinfo.err = jpeg_std_error(&je.pub);
    je.pub.error_exit = jpeg_exit_fn;
    je.pub.emit_message = jpeg_quiet_fn;
    if (setjmp(je.jb)) {
        char msg[JMSG_LENGTH_MAX];
        je.pub.format_message((j_common_ptr)&cinfo, msg);
        jpeg_destroy_compress(&cinfo);
        free(row);
        free(mem);
        return cbi_err(err, CB_ERR_INTERNAL, "JPEG: %s", msg);
    }
    jpeg_create_compress(&cinfo);
    jpeg_mem_dest(&cinfo, &mem, &mlen);
    int colour = img->channels >= 3;
    cinfo.image_width = (JDIMENSION)img->width;
    cinfo.image_height = (JDIMENSION)img->height;
    cinfo.input_components = colour ? 3 : 1;
    cinfo.in_color_space = colour ? JCS_RGB : JCS_GRAYSCALE;
    jpeg_set_defaults(&cinfo);
    jpeg_set_quality(&cinfo, 92, TRUE);
    jpeg_start_compress(&cinfo, TRUE);
    if (img->icc && img->icc_size)
        jpeg_write_icc_profile(&cinfo, img->icc, (unsigned int)img->icc_size);
    row = malloc(img->width * 3);
    if (!row) {
        jpeg_destroy_compress(&cinfo);
        free(mem);
        return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    }
    size_t c = (size_t)img->channels, k = (size_t)cinfo.input_components;
    for (size_t y = 0; y < img->height; y++) {
        const unsigned char *src = (const unsigned char *)img->pixels + y * img->width * c;
        for (size_t x = 0; x < img->width; x++)
            for (size_t q = 0; q < k; q++) row[x * k + q] = src[x * c + q]; /* alpha dropped */
        JSAMPROW r = row;
        jpeg_write_scanlines(&cinfo, &r, 1);
    }
    jpeg_finish_compress(&cinfo);
    jpeg_destroy_compress(&cinfo);
    free(row);
    *data = mem;
    *size = mlen;
    return CB_OK;
}

/* ---- entry points ------------------------------------------------------- */

cb_result cb_image_read_memory(const void *data, size_t size, const char *name,
                               size_t max_pixels, cb_image *out, cb_error *err)
{
    memset(out, 0, sizeof *out);
    if (!name) name = "";
    if (!max_pixels) max_pixels = CB_IMAGE_MAX_PIXELS_DEFAULT;
    const unsigned char *d = data;
    if (size >= 8 && png_sig_cmp(d, 0, 8) == 0)
        return read_png(data, size, name, max_pixels, out, err);
    if (size >= 3 && d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF)
        return read_jpeg(data, size, name, max_pixels, out, err);
    return cbi_fail(err, CB_ERR_FORMAT, name, 0, -1, "not a PNG or JPEG image");
}

cb_result cb_image_read_file(const char *path, size_t max_pixels, cb_image *out, cb_error *err)
{
    memset(out, 0, sizeof *out);
    void *data;
    size_t size;
    cb_result r = cbi_read_whole_file(path, &data, &size, err);
    if (r) return r;
    r = cb_image_read_memory(data, size, path, max_pixels, out, err);
    free(data);
    return r;
}

cb_result cb_image_write_file(const char *path, const cb_image *img, cb_error *err)
{
    const char *dot = strrchr(path, '.');
    int jpeg = dot && (strcasecmp(dot, ".jpg") == 0 || strcasecmp(dot, ".jpeg") == 0);
    void *data;
    size_t size;
    cb_result r = jpeg ? write_jpeg(img, &data, &size, err)
                       : cb_image_write_png_memory(img, &data, &size, err);
    if (r) return r;
    size_t plen = strlen(path);
    char *tmp = malloc(plen + 5);
    if (!tmp) {
        free(data);
        return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    }
    memcpy(tmp, path, plen);
    memcpy(tmp + plen, ".tmp", 5);
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        r = cbi_fail(err, CB_ERR_IO, path, 0, -1, "cannot create: %s", strerror(errno));
        goto out;
    }
    int bad = fwrite(data, 1, size, f) != size;
    bad |= fclose(f) != 0;
    if (bad || rename(tmp, path) != 0) {
        r = cbi_fail(err, CB_ERR_IO, path, 0, -1, "write failed: %s", strerror(errno));
        remove(tmp);
    }
out:
    free(tmp);
    free(data);
    return r;
}
